//! One robot's tick, without I/O (paper Fig. 2: perception → Kalman filter → consensus → Tello
//! command): boxes, odometry and neighbours' states in, a [`TickReport`] out. The runtime
//! decides *when* a tick runs and with which neighbour states; this decides *what* it computes.
//!
//! Stages, in order: the [`Estimator`] (localization, gate, association, filter; eq.
//! kalman_filter), the [`Initiator`] (may the estimate steer yet?), the consensus law (eq.
//! ctrl_pr) on the neighbours the runtime hands in, tilt and its limit, the altitude loop, and
//! the Tello rc mapping.

use crate::camera::PinholeCamera;
use crate::coordination::tilt::tilt_from_acceleration;
use crate::coordination::{
    AltitudePid, AltitudePidConfig, ConsensusController, ConsensusGains, Neighbour, OwnEstimate,
    RcCommand, ReferenceVelocity, ResilientConfig, TelloRcConfig, Tilt, TiltSaturation,
};
use crate::estimator::{Estimator, EstimatorConfig, StepError, StepInput, StepOutput};
use crate::initiation::{Initiator, TrackStart};
use crate::localization::BoxObservation;
use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The coordination chain's parameters (the experiment's `[coordination]`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoordinationConfig {
    /// α, γ of eq. ctrl_pr.
    pub gains: ConsensusGains,
    /// v_ref profile.
    pub reference: ReferenceVelocity,
    /// Tilt limit.
    pub saturation: TiltSaturation,
    /// Tilt → Tello rc percent.
    pub rc: TelloRcConfig,
    /// Altitude loop.
    pub altitude: AltitudePidConfig,
    /// Resilient consensus (`{ method = "wmsr", f = 1 }`); absent: eq. ctrl_pr as the paper.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub resilient: Option<ResilientConfig>,
}

impl CoordinationConfig {
    /// Checks every part (gains, reference, tilt limit, rc mapping, altitude loop), so that a bad
    /// `[coordination]` is refused at load, before any robot flies.
    ///
    /// # Errors
    /// [`ConfigError::Coordination`] naming the field (`coordination.saturation.max_abs_rad …`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let part = |part| move |error| ConfigError::Coordination { part, error };
        self.gains.validate().map_err(part("gains"))?;
        self.reference.validate().map_err(part("reference"))?;
        self.saturation.validate().map_err(part("saturation"))?;
        self.rc.validate().map_err(part("rc"))?;
        self.altitude.validate().map_err(part("altitude"))?;
        if let Some(r) = &self.resilient {
            r.validate().map_err(part("resilient"))?;
        }
        Ok(())
    }
}

/// Everything one robot's pipeline is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct PipelineConfig {
    /// Camera, localization, filter and gate.
    pub estimator: EstimatorConfig,
    /// Consensus, reference, tilt limit, rc mapping and altitude loop.
    pub coordination: CoordinationConfig,
    /// When the track counts as started.
    pub start: TrackStart,
    /// T_s assumed on the first tick and wherever two ticks carry the same time, s.
    pub nominal_dt: f64,
    /// Formation offsets p*_j of every robot of the team, world x-y, m, by robot index.
    pub offsets: Vec<Vector2<f64>>,
    /// This robot's index into `offsets`.
    pub index: usize,
}

/// Why a pipeline cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `[estimator]`. (Not a `source`: the message holds the inner one already, and a chain
    /// would print it twice.)
    #[error("estimator.{0}")]
    Estimator(crate::estimator::ConfigError),
    /// `[estimator.camera]`.
    #[error("estimator.camera.{0}")]
    Camera(crate::camera::CameraError),
    /// One of `[coordination]`'s parts (`error` names the field below `[coordination]`).
    #[error("coordination.{error}")]
    Coordination {
        /// Which part.
        part: &'static str,
        /// What is wrong with it.
        error: crate::coordination::CoordinationError,
    },
    /// `nominal_dt` is not a positive number.
    #[error("the nominal tick length must be positive, got {0}")]
    NominalDt(f64),
    /// The robot's index is not in the offsets.
    #[error("robot index {index} out of range for {n} formation offsets")]
    Index {
        /// The index.
        index: usize,
        /// Number of offsets.
        n: usize,
    },
}

impl From<crate::estimator::ConfigError> for ConfigError {
    fn from(e: crate::estimator::ConfigError) -> Self {
        Self::Estimator(e)
    }
}

impl From<crate::camera::CameraError> for ConfigError {
    fn from(e: crate::camera::CameraError) -> Self {
        Self::Camera(e)
    }
}

/// Why a tick was refused (the pipeline is left as it was).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TickError {
    /// The estimator refused the step (a time stamp that is not finite or went backwards).
    #[error("tick {k}: estimator step")]
    Step {
        /// The tick.
        k: u64,
        /// Why.
        #[source]
        source: StepError,
    },
}

/// The odometry of one tick (VIO on a simulated robot, a Tello's state strings on a real one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Body attitude in W.
    pub attitude: UnitQuaternion<f64>,
    /// Velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// Height above the floor, m, when the robot measures it.
    pub height: Option<f64>,
}

/// A VIO quaternion `[w, x, y, z]` as a unit quaternion; a degenerate one is the identity, so a
/// corrupt attitude cannot inject NaN (the estimator's rotation check would reject it anyway).
pub fn attitude_from_wxyz(q: &[f64; 4]) -> UnitQuaternion<f64> {
    let q = Quaternion::new(q[0], q[1], q[2], q[3]);
    if q.coords.iter().all(|v| v.is_finite()) && q.norm() > 1e-6 {
        UnitQuaternion::from_quaternion(q)
    } else {
        UnitQuaternion::identity()
    }
}

/// A neighbour's latest state as the consensus law needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourState {
    /// Index of the neighbour in the team's robot list.
    pub index: usize,
    /// a_ij at this tick.
    pub weight: f64,
    /// p̂_j, world x-y.
    pub position: [f64; 2],
}

/// The inputs of tick k.
#[derive(Debug, Clone, Copy)]
pub struct TickInput<'a> {
    /// The tick.
    pub k: u64,
    /// Its time, s (simulated in lockstep, wall in realtime).
    pub t: f64,
    /// The frame's boxes.
    pub boxes: &'a [BoxObservation],
    /// The tick's odometry.
    pub odometry: &'a Odometry,
    /// The neighbours the graph in force gives at k, with usable states.
    pub neighbours: &'a [NeighbourState],
}

/// Where the tick's time went.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickTimings {
    /// Localization, gating and the filter (one estimator step).
    pub estimation: Duration,
    /// Consensus, tilt, altitude and rc.
    pub coordination: Duration,
    /// The whole tick.
    pub total: Duration,
}

/// What tick k produced.
#[derive(Debug, Clone, Copy)]
pub struct TickReport {
    /// The tick.
    pub k: u64,
    /// Its time, s.
    pub t: f64,
    /// The estimator's step: (x̂_k, P_k) with ṽ = v − v_ref, ‖P_k‖₂, the association, NIS,
    /// observability and the rejected boxes.
    pub step: StepOutput,
    /// v̂ in W (the filter's ṽ plus v_ref), m/s.
    pub velocity: Vector3<f64>,
    /// Boxes the frame had.
    pub candidates: usize,
    /// The commanded tilt after the limit.
    pub tilt: Tilt,
    /// The altitude loop's vertical speed, m/s.
    pub vertical_speed: f64,
    /// The Tello rc command.
    pub rc: RcCommand,
    /// Neighbours with a_ij > 0 whose states entered eq. ctrl_pr.
    pub neighbours_used: usize,
    /// With `[coordination] resilient`: neighbour values W-MSR trimmed on x and on y.
    pub trimmed: [usize; 2],
    /// The initiator's claim for the state message ([`Initiator::claim`]).
    pub localized: Option<bool>,
    /// Time per stage.
    pub timings: TickTimings,
}

impl TickReport {
    /// Whether a position was associated (β̄_k = 1).
    pub fn accepted(&self) -> bool {
        self.step.accepted.is_some()
    }
}

/// One robot's pipeline with its state across ticks.
pub struct Pipeline {
    index: usize,
    offsets: Vec<Vector2<f64>>,
    nominal_dt: f64,
    camera: PinholeCamera,
    estimator: Estimator,
    initiator: Initiator,
    consensus: ConsensusController,
    reference: ReferenceVelocity,
    saturation: TiltSaturation,
    rc: TelloRcConfig,
    altitude: AltitudePid,
    last_t: Option<f64>,
}

impl Pipeline {
    /// Builds the pipeline, validating every part of the configuration.
    pub fn new(cfg: &PipelineConfig) -> Result<Self, ConfigError> {
        if !(cfg.nominal_dt.is_finite() && cfg.nominal_dt > 0.0) {
            return Err(ConfigError::NominalDt(cfg.nominal_dt));
        }
        if cfg.index >= cfg.offsets.len() {
            return Err(ConfigError::Index { index: cfg.index, n: cfg.offsets.len() });
        }
        let c = &cfg.coordination;
        c.validate()?;
        let part = |part| move |error| ConfigError::Coordination { part, error };
        Ok(Self {
            index: cfg.index,
            offsets: cfg.offsets.clone(),
            nominal_dt: cfg.nominal_dt,
            camera: PinholeCamera::new(&cfg.estimator.camera)?,
            estimator: Estimator::new(&cfg.estimator)?,
            initiator: Initiator::new(cfg.start),
            consensus: ConsensusController::new(c.gains)
                .and_then(|ctl| ctl.resilient(c.resilient))
                .map_err(part("gains"))?,
            reference: c.reference,
            saturation: c.saturation,
            rc: c.rc,
            altitude: AltitudePid::new(c.altitude).map_err(part("altitude"))?,
            last_t: None,
        })
    }

    /// The estimator (its totals: rejections, missed measurements).
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// Runs tick k.
    pub fn tick(&mut self, input: &TickInput<'_>) -> Result<TickReport, TickError> {
        let started = Instant::now();
        let TickInput { k, t, boxes, odometry, neighbours } = *input;
        let dt = self.last_t.map_or(self.nominal_dt, |p| t - p);
        let yaw = odometry.attitude.euler_angles().2;
        let r_wc = self.camera.r_wc(&odometry.attitude);
        let v_ref = self.reference.velocity(k);
        let v_ref3 = Vector3::new(v_ref.x, v_ref.y, 0.0);
        let velocity = odometry.velocity - v_ref3;
        let step = self
            .estimator
            .step(&StepInput { t, r_wc, velocity: Some(velocity), boxes })
            .map_err(|source| TickError::Step { k, source })?;
        let estimated = started.elapsed();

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
        self.initiator.observe(step.accepted.is_some());
        let mut trimmed = [0, 0];
        let u = if !self.initiator.confirmed() {
            // x̂ is still x̂_0 = 0, metres from the truth: flying on it would throw the whole
            // formation off. Hover until the track starts.
            Vector2::zeros()
        } else {
            rate.and_then(|rate| self.consensus.control(&own, &own_offset, &used, &rate))
                .map(|o| {
                    trimmed = o.trimmed;
                    o.u
                })
                // Hover rather than fly on a non-finite estimate; the report records the tick.
                .unwrap_or_default()
        };
        let tilt = tilt_from_acceleration(&u, yaw).unwrap_or_default();
        let (tilt, _) = self.saturation.apply(&tilt);
        let height = odometry.height.unwrap_or(x[2]);
        let climb = self.altitude.update(height, dt).vertical_speed_m_s;
        let rc = self.rc.from_tilt(&tilt, climb, 0.0).command;
        self.last_t = Some(t);
        let total = started.elapsed();
        Ok(TickReport {
            k,
            t,
            step,
            velocity: Vector3::new(x[3] + v_ref3.x, x[4] + v_ref3.y, x[5]),
            candidates: boxes.len(),
            tilt,
            vertical_speed: climb,
            rc,
            neighbours_used: used.iter().filter(|n| n.weight > 0.0).count(),
            trimmed,
            localized: self.initiator.claim(),
            timings: TickTimings { estimation: estimated, coordination: total - estimated, total },
        })
    }
}
