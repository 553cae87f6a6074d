//! One robot's tick, without I/O: detections and VIO in, estimate and command out (paper Fig. 2:
//! perception → Kalman filter → consensus → Tello command). The node loop (`agent.rs`) decides
//! *when* a tick runs and with which neighbour states; this decides *what* it computes.

use crate::experiment::Experiment;
use crate::runlog::LogRow;
use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::coordination::tilt::tilt_from_acceleration;
use advswarm_agent::coordination::{
    AltitudePid, ConsensusController, Neighbour, OwnEstimate, ReferenceVelocity, TelloRcConfig,
    TiltSaturation,
};
use advswarm_agent::estimator::{Estimator, StepInput};
use advswarm_agent::localization::BoxObservation;
use advswarm_protocol::{
    Command, Covariance6, Detections, Header, RejectCounts, RobotId, State, SwarmName, Telemetry,
    Timings, Vio,
};
use anyhow::Context;
use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use std::time::Instant;

/// A neighbour's latest state as the consensus law needs it.
#[derive(Debug, Clone, Copy)]
pub struct NeighbourState {
    /// Index of the neighbour in the experiment's robot list.
    pub index: usize,
    /// a_ij at this tick.
    pub weight: f64,
    /// p̂_j, world x-y.
    pub position: [f64; 2],
}

/// What one tick produced: the three messages to publish and the log row.
pub struct TickOutput {
    /// `<robot>/state`.
    pub state: State,
    /// `<robot>/cmd`.
    pub command: Command,
    /// `<robot>/telemetry`.
    pub telemetry: Telemetry,
    /// The agent's log row (truth columns empty).
    pub row: LogRow,
}

/// The per-robot pipeline with its state across ticks.
pub struct AgentCore {
    swarm: SwarmName,
    robot: RobotId,
    index: usize,
    offsets: Vec<Vector2<f64>>,
    nominal_dt: f64,
    camera: PinholeCamera,
    estimator: Estimator,
    consensus: ConsensusController,
    reference: ReferenceVelocity,
    saturation: TiltSaturation,
    rc: TelloRcConfig,
    altitude: AltitudePid,
    last_t: Option<f64>,
    boxes: Vec<BoxObservation>,
    hold_until_fix: bool,
    /// Whether a position has ever been associated: before that x̂ is still x̂_0 = 0.
    fixed: bool,
}

impl AgentCore {
    /// Builds robot `index`'s pipeline from the experiment.
    pub fn new(exp: &Experiment, index: usize) -> anyhow::Result<Self> {
        let estimator = Estimator::new(&exp.estimator)
            .map_err(|e| anyhow::anyhow!("estimator configuration: {e}"))?;
        let camera = PinholeCamera::new(&exp.estimator.camera)
            .map_err(|e| anyhow::anyhow!("estimator.camera: {e}"))?;
        let c = &exp.coordination;
        Ok(Self {
            swarm: exp.swarm().clone(),
            robot: exp.robot_id(index).clone(),
            index,
            offsets: exp.robots.iter().map(|r| Vector2::from(r.offset)).collect(),
            nominal_dt: exp.experiment.dt_s,
            camera,
            estimator,
            consensus: ConsensusController::new(c.gains)
                .map_err(|e| anyhow::anyhow!("coordination.gains: {e}"))?,
            reference: c.reference,
            saturation: c.saturation,
            rc: c.rc,
            altitude: AltitudePid::new(c.altitude)
                .map_err(|e| anyhow::anyhow!("coordination.altitude: {e}"))?,
            last_t: None,
            boxes: Vec::new(),
            hold_until_fix: exp.agent.hold_until_fix,
            fixed: false,
        })
    }

    /// Runs tick k on this frame's detections and VIO sample with the neighbours' states.
    /// `t` is the tick's time in seconds (simulated in lockstep, wall in realtime).
    pub fn tick(
        &mut self,
        k: u64,
        t: f64,
        detections: &Detections,
        vio: &Vio,
        neighbours: &[NeighbourState],
        stale: u32,
    ) -> anyhow::Result<TickOutput> {
        let started = Instant::now();
        let dt = self.last_t.map_or(self.nominal_dt, |p| t - p);
        let attitude = attitude(&vio.attitude);
        let yaw = attitude.euler_angles().2;
        let r_wc = self.camera.r_wc(&attitude);
        let v_ref = self.reference.velocity(k);
        let v_ref3 = Vector3::new(v_ref.x, v_ref.y, 0.0);
        let velocity = Vector3::from(vio.velocity) - v_ref3;
        self.boxes.clear();
        self.boxes.extend(detections.boxes.iter().map(|d| BoxObservation {
            class: i64::from(d.class),
            conf: d.conf,
            xywh: d.xywh,
        }));
        let step = self
            .estimator
            .step(&StepInput { t, r_wc, velocity: Some(velocity), boxes: &self.boxes })
            .with_context(|| format!("tick {k}: estimator step"))?;
        let perceived = started.elapsed();

        // eq. ctrl_pr over this tick's neighbours; the filter's velocity is already ṽ = v − v_ref.
        let x = step.state.x;
        let own = OwnEstimate::from_state3(
            &x.fixed_rows::<3>(0).into_owned(),
            &x.fixed_rows::<3>(3).into_owned(),
        );
        let used: Vec<Neighbour> = neighbours
            .iter()
            .map(|n| {
                let offset = self.offsets.get(n.index).copied().unwrap_or_default();
                Neighbour::new(n.weight, Vector2::from(n.position), offset)
            })
            .collect();
        let rate = self.reference.rate(k, if dt > 0.0 { dt } else { self.nominal_dt });
        let own_offset = self.offsets[self.index];
        self.fixed |= step.accepted.is_some();
        let u = if self.hold_until_fix && !self.fixed {
            // x̂ is still x̂_0 = 0, metres from the truth: flying on it would throw the whole
            // formation off. Hover until the first box is associated.
            Vector2::zeros()
        } else {
            rate.and_then(|rate| self.consensus.control(&own, &own_offset, &used, &rate))
                .map(|o| o.u)
                // Hover rather than fly on a non-finite estimate; the row records the tick.
                .unwrap_or_default()
        };
        let tilt = tilt_from_acceleration(&u, yaw).unwrap_or_default();
        let (tilt, _) = self.saturation.apply(&tilt);
        let height = vio.height.unwrap_or(x[2]);
        let climb = self.altitude.update(height, dt).vertical_speed_m_s;
        let rc = self.rc.from_tilt(&tilt, climb, 0.0).command;
        self.last_t = Some(t);
        let total = started.elapsed();

        let header =
            Header::new(self.swarm.clone(), self.robot.clone(), k, detections.header.stamp_ns);
        let p = step.state.p;
        let mut cov = [0.0; 36];
        for i in 0..6 {
            for j in 0..6 {
                cov[i * 6 + j] = p[(i, j)];
            }
        }
        let accepted = step.accepted.is_some();
        let r = &step.rejections;
        let rejected = RejectCounts {
            non_finite: sat(r.non_finite),
            non_positive_size: sat(r.non_positive_size),
            confidence_out_of_range: sat(r.confidence_out_of_range),
            centre_outside_image: sat(r.centre_outside_image),
            unknown_class: sat(r.unknown_class),
            other_class: sat(r.other_class),
            gated_out: sat(r.gated_out),
            over_capacity: sat(r.over_capacity),
        };
        let us = |d: std::time::Duration| d.as_secs_f64() * 1e6;
        let row = LogRow {
            robot: self.robot.as_str().to_owned(),
            tick: k,
            t,
            est_x: x[0],
            est_y: x[1],
            est_z: x[2],
            est_vx: x[3] + v_ref3.x,
            est_vy: x[4] + v_ref3.y,
            est_vz: x[5],
            p_x: p[(0, 0)],
            p_y: p[(1, 1)],
            p_z: p[(2, 2)],
            p_vx: p[(3, 3)],
            p_vy: p[(4, 4)],
            p_vz: p[(5, 5)],
            p_norm2: step.p_norm2,
            accepted,
            accepted_box: step.accepted.map(|a| sat(a as u64)),
            candidates: sat(detections.boxes.len() as u64),
            rejected: rejected.total(),
            nis: step.nis,
            obs_ratio: step.obs_ratio,
            positive_definite: step.positive_definite,
            tilt_pitch: tilt.pitch,
            tilt_roll: tilt.roll,
            vertical_speed: climb,
            rc_roll: rc.roll,
            rc_pitch: rc.pitch,
            rc_throttle: rc.throttle,
            rc_yaw: rc.yaw,
            neighbours_used: sat(used.iter().filter(|n| n.weight > 0.0).count() as u64),
            neighbours_stale: stale,
            topology_tick: None,
            iter_us: us(total),
            true_x: None,
            true_y: None,
            true_z: None,
            true_vx: None,
            true_vy: None,
            true_vz: None,
        };
        Ok(TickOutput {
            state: State {
                header: header.clone(),
                position: [x[0], x[1], x[2]],
                velocity: [row.est_vx, row.est_vy, row.est_vz],
                covariance: Covariance6(cov),
                position_measured: accepted,
                obs_ratio: step.obs_ratio,
                localized: self.hold_until_fix.then_some(self.fixed),
            },
            command: Command {
                header: header.clone(),
                tilt: [tilt.pitch, tilt.roll],
                vertical_speed: climb,
                yaw_rate: 0.0,
                rc: [rc.roll, rc.pitch, rc.throttle, rc.yaw],
            },
            telemetry: Telemetry {
                header,
                candidates: row.candidates,
                accepted: step.accepted.map(|a| sat(a as u64)),
                rejected,
                nis: step.nis,
                p_norm2: step.p_norm2,
                positive_definite: step.positive_definite,
                // Localization, gating and filtering are one estimator step (the detector runs
                // upstream), so all of it is reported as estimation.
                timings_us: Timings {
                    perception: 0.0,
                    estimation: us(perceived),
                    coordination: us(total - perceived),
                    total: us(total),
                },
            },
            row,
        })
    }
}

/// A VIO quaternion `[w, x, y, z]` as a unit quaternion; a degenerate one is the identity, so a
/// corrupt attitude cannot inject NaN (the estimator's rotation check would reject it anyway).
fn attitude(q: &[f64; 4]) -> UnitQuaternion<f64> {
    let q = Quaternion::new(q[0], q[1], q[2], q[3]);
    if q.coords.iter().all(|v| v.is_finite()) && q.norm() > 1e-6 {
        UnitQuaternion::from_quaternion(q)
    } else {
        UnitQuaternion::identity()
    }
}

fn sat(v: u64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}
