//! The world: N drones around one landmark at the origin, stepped under Tello rc commands and
//! sensed through the oracle camera, VIO and a height sensor. No I/O, no clocks, no threads:
//! the same configuration, seed and call sequence give bit-identical numbers.

use advswarm_agent::camera::PinholeCamera;
use advswarm_protocol::Detection;
use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::dynamics::{DroneState, Dynamics};
use crate::noise::{BoxDraws, StepDraws, dynamics_rng, gust_update, normal3, sensing_rng};
use crate::oracle::Oracle;
use crate::rc::FlightCommand;
use crate::vio::Vio;
use crate::{WorldConfig, WorldError};

/// The most sub-steps one [`World::step`] may take; a longer `dt` is refused.
pub const MAX_SUBSTEPS: usize = 1_000_000;

/// A drone's name and initial pose (at rest, level).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneSpec {
    /// Unique, non-empty name (the runtime's robot id).
    pub name: String,
    /// Initial position, robot minus landmark in W (FLU, z up), m; z ≥ 0.
    pub position: [f64; 3],
    /// Initial yaw ψ about W's z axis, rad (0 = facing +x, the landmark's side for x < 0).
    #[serde(default)]
    pub yaw: f64,
}

/// The exact state of one drone, for metrics only (never for the agents).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthSample {
    /// Robot minus landmark in W, m.
    pub position: [f64; 3],
    /// Velocity in W, m/s.
    pub velocity: [f64; 3],
    /// Unit quaternion [w, x, y, z], body→world, with w ≥ 0.
    pub attitude: [f64; 4],
}

/// What drone i's sensors report at the current time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensed {
    /// Oracle camera boxes: the landmark first (if seen), then the other drones by index.
    pub detections: Vec<Detection>,
    /// Image width the boxes refer to, pixels.
    pub image_width: u32,
    /// Image height the boxes refer to, pixels.
    pub image_height: u32,
    /// VIO velocity in W with noise, m/s.
    pub velocity: [f64; 3],
    /// VIO attitude [w, x, y, z] body→world with noise, w ≥ 0.
    pub attitude: [f64; 4],
    /// Variance of the VIO velocity noise per axis, (m/s)².
    pub velocity_var: [f64; 3],
    /// Height above the ground with noise, m (may read slightly negative on the ground).
    pub height: f64,
}

/// The mutable part of one drone that a step advances (cloned, advanced, then committed, so a
/// failed step changes nothing).
#[derive(Debug, Clone)]
struct Body {
    state: DroneState,
    /// Current Ornstein–Uhlenbeck gust acceleration, m/s².
    gust: [f64; 3],
    /// Stream 2i: process noise and gusts.
    rng: ChaCha8Rng,
    /// Number of steps in which the ground clamp acted.
    ground_contacts: u64,
    /// Whether the ground clamp acted in the last step.
    on_ground: bool,
    /// Motors running (the default). With them off the drone sits on the ground, level and
    /// still: a virtual Tello before takeoff, after landing or after `emergency`.
    motors: bool,
}

/// The simulated world. See the crate documentation for the model.
#[derive(Debug, Clone)]
pub struct World {
    cfg: WorldConfig,
    camera: PinholeCamera,
    dynamics: Dynamics,
    oracle: Oracle,
    vio: Vio,
    names: Vec<String>,
    bodies: Vec<Body>,
    /// Stream 2i + 1 of drone i: sensing. Kept apart from `bodies` so that sensing drone i can
    /// borrow its stream while reading every drone's position.
    sense_rngs: Vec<ChaCha8Rng>,
    time: f64,
}

/// Canonical [w, x, y, z] of a unit quaternion (w ≥ 0, since q and −q are the same rotation).
fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

fn check_drone(index: usize, d: &DroneSpec, seen: &[DroneSpec]) -> Result<(), WorldError> {
    let bad = |field, reason: &str| WorldError::InvalidDrone {
        index,
        name: d.name.clone(),
        field,
        reason: reason.to_owned(),
    };
    if d.name.is_empty() {
        return Err(bad("name", "must not be empty"));
    }
    if seen.iter().any(|s| s.name == d.name) {
        return Err(bad("name", "duplicate name"));
    }
    if !d.position.iter().all(|v| v.is_finite()) {
        return Err(bad("position", "all components must be finite"));
    }
    if d.position[2] < 0.0 {
        return Err(bad("position", "z must be >= 0 (the ground is z = 0)"));
    }
    if !d.yaw.is_finite() {
        return Err(bad("yaw", "must be finite"));
    }
    Ok(())
}

impl World {
    /// Builds a world: validates `cfg` and `drones`, places each drone at rest and level, seeds
    /// drone i's streams 2i (dynamics) and 2i + 1 (sensing) of `ChaCha8Rng::seed_from_u64(seed)`
    /// and draws each gust from its stationary distribution.
    ///
    /// # Errors
    /// [`WorldError::InvalidConfig`], [`WorldError::Camera`] or [`WorldError::InvalidDrone`].
    pub fn new(cfg: &WorldConfig, drones: &[DroneSpec], seed: u64) -> Result<World, WorldError> {
        cfg.validate()?;
        for (i, d) in drones.iter().enumerate() {
            check_drone(i, d, &drones[..i])?;
        }
        let camera = PinholeCamera::new(&cfg.camera)?;
        let bodies = drones
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let mut rng = dynamics_rng(seed, i);
                let gust = normal3(&mut rng).map(|n| n * cfg.wind.gust_sigma);
                Body {
                    state: DroneState::at_rest(Vector3::from(d.position), d.yaw),
                    gust,
                    rng,
                    ground_contacts: 0,
                    on_ground: false,
                    motors: true,
                }
            })
            .collect();
        Ok(World {
            cfg: cfg.clone(),
            oracle: Oracle::new(&cfg.oracle, camera.clone()),
            camera,
            dynamics: Dynamics::new(&cfg.dynamics),
            vio: Vio::new(&cfg.vio),
            names: drones.iter().map(|d| d.name.clone()).collect(),
            bodies,
            sense_rngs: (0..drones.len()).map(|i| sensing_rng(seed, i)).collect(),
            time: 0.0,
        })
    }

    /// Number of drones.
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether the world has no drones.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Simulated seconds since the start (the sum of the `dt` of every successful step).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The drones' names, in index order.
    pub fn names(&self) -> Vec<String> {
        self.names.clone()
    }

    /// The index of the drone called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The configuration the world was built from.
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    /// The camera every drone carries.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// The full exact state of drone `i` (tilt and yaw included), for metrics and tests.
    pub fn state(&self, i: usize) -> Option<&DroneState> {
        self.bodies.get(i).map(|b| &b.state)
    }

    /// Switches drone `i`'s motors. Off, the drone drops to the ground (z = 0) and stays there,
    /// level and at rest, until they are on again; its random streams are not drawn meanwhile.
    /// Returns false if there is no drone `i`.
    pub fn set_motors(&mut self, i: usize, on: bool) -> bool {
        let Some(body) = self.bodies.get_mut(i) else { return false };
        body.motors = on;
        if !on {
            body.state.position.z = 0.0;
            body.state.velocity = Vector3::zeros();
            body.state.tilt = Default::default();
            body.on_ground = true;
        }
        true
    }

    /// Whether drone `i`'s motors are running.
    pub fn motors(&self, i: usize) -> Option<bool> {
        self.bodies.get(i).map(|b| b.motors)
    }

    /// In how many steps the ground clamp (z = 0) has acted on drone `i`.
    pub fn ground_contacts(&self, i: usize) -> Option<u64> {
        self.bodies.get(i).map(|b| b.ground_contacts)
    }

    /// Whether the ground clamp acted on drone `i` during the last step.
    pub fn on_ground(&self, i: usize) -> Option<bool> {
        self.bodies.get(i).map(|b| b.on_ground)
    }

    /// Integrates `dt` seconds holding each drone's Tello rc command `[roll, pitch, throttle,
    /// yaw]` percent (index i = drone i), in equal sub-steps of at most `max_substep`.
    ///
    /// Per sub-step and drone: the disturbance d = wind constant + gust + σ_a ξ / √h (white
    /// acceleration noise of intensity σ_a), then the model of eq. ol_sys__ (see
    /// [`crate::dynamics`]), then the gust's exact Ornstein–Uhlenbeck update. On error nothing
    /// changes.
    ///
    /// # Errors
    /// [`WorldError::InvalidDt`], [`WorldError::CommandCount`], [`WorldError::TooManySubsteps`],
    /// [`WorldError::NonFiniteState`].
    pub fn step(&mut self, dt: f64, rc: &[[i8; 4]]) -> Result<(), WorldError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(WorldError::InvalidDt(dt));
        }
        if rc.len() != self.bodies.len() {
            return Err(WorldError::CommandCount { expected: self.bodies.len(), got: rc.len() });
        }
        let max_substep = self.cfg.max_substep;
        // The relative slack keeps e.g. 0.02 / 0.005 = 4.000000000000001 at 4 sub-steps.
        let substeps = (dt / max_substep * (1.0 - 1e-12)).ceil().max(1.0);
        if substeps > MAX_SUBSTEPS as f64 {
            return Err(WorldError::TooManySubsteps {
                dt,
                max_substep,
                substeps,
                limit: MAX_SUBSTEPS,
            });
        }
        let h = dt / substeps;
        let mut next = self.bodies.clone();
        for (i, (body, rc)) in next.iter_mut().zip(rc).enumerate() {
            self.advance(i, body, rc, h, substeps as usize)?;
        }
        self.bodies = next;
        self.time += dt;
        Ok(())
    }

    /// Drone `i`'s `n` sub-steps of `h` seconds under one rc command.
    fn advance(
        &self,
        i: usize,
        body: &mut Body,
        rc: &[i8; 4],
        h: f64,
        n: usize,
    ) -> Result<(), WorldError> {
        if !body.motors {
            return Ok(());
        }
        let (dy, wind) = (&self.cfg.dynamics, &self.cfg.wind);
        let mut cmd = FlightCommand::from_rc(*rc, &dy.rc);
        cmd.tilt = self.dynamics.saturate(&cmd.tilt);
        // Piecewise-constant white noise: std σ/√h per sub-step gives intensity σ.
        let (sxy, sz) = (dy.accel_noise_xy / h.sqrt(), dy.accel_noise_z / h.sqrt());
        let mut clamped = false;
        for _ in 0..n {
            let draws = StepDraws::sample(&mut body.rng);
            let d = Vector3::new(
                wind.constant[0] + body.gust[0] + sxy * draws.accel[0],
                wind.constant[1] + body.gust[1] + sxy * draws.accel[1],
                wind.constant[2] + body.gust[2] + sz * draws.accel[2],
            );
            clamped |= self.dynamics.substep(i, &mut body.state, &cmd, &d, h)?;
            gust_update(&mut body.gust, wind.gust_sigma, wind.gust_tau, h, &draws.gust);
        }
        if !body.state.is_finite() || !body.gust.iter().all(|g| g.is_finite()) {
            return Err(WorldError::NonFiniteState(i));
        }
        body.on_ground = clamped;
        body.ground_contacts += u64::from(clamped);
        Ok(())
    }

    /// The exact state of drone `i`; `None` if there is no such drone.
    pub fn truth(&self, i: usize) -> Option<TruthSample> {
        let s = &self.bodies.get(i)?.state;
        Some(TruthSample {
            position: s.position.into(),
            velocity: s.velocity.into(),
            attitude: wxyz(&s.attitude()),
        })
    }

    /// Drone `i`'s noisy sensor outputs at the current time; `None` if there is no such drone.
    ///
    /// Every call draws fresh noise from drone i's own sensing stream, in a fixed order: VIO
    /// (7 normals), then one box's worth of draws for the landmark and for each other drone by
    /// index, used or not. The boxes are projected with the *true* attitude (the camera is where
    /// the drone really points), the attitude reported is VIO's.
    pub fn sense(&mut self, i: usize) -> Option<Sensed> {
        let state = self.bodies.get(i)?.state;
        let rng = self.sense_rngs.get_mut(i)?;
        let vio = self.vio.read(&state, rng);
        let positions: Vec<Vector3<f64>> = self.bodies.iter().map(|b| b.state.position).collect();
        let r_wc = self.camera.r_wc(&state.attitude());
        let detections = self.oracle.detect(i, &positions, &r_wc, || BoxDraws::sample(rng));
        Some(Sensed {
            detections,
            image_width: self.cfg.camera.width,
            image_height: self.cfg.camera.height,
            velocity: vio.velocity.into(),
            attitude: wxyz(&vio.attitude),
            velocity_var: vio.velocity_var,
            height: vio.height,
        })
    }
}
