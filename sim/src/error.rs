//! Why the world refused a configuration, a drone list or a step. Every refusal leaves the world
//! unchanged, so the runtime can log it and carry on (or stop) without a half-applied step.

use advswarm_agent::camera::CameraError;

/// The errors of [`crate::World`] and [`crate::WorldConfig::validate`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// A configuration value is out of its documented range. `field` is the TOML path below the
    /// world section, e.g. `dynamics.attitude_tau`.
    #[error("invalid world config field `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong with it, including the value.
        reason: String,
    },
    /// The camera section does not describe a usable pinhole camera. (Not a `source`: the
    /// message holds it, and an error chain would print it twice.)
    #[error("invalid world config: camera.{0}")]
    Camera(CameraError),
    /// A drone's initial specification is unusable (empty or duplicate name, non-finite number,
    /// start below the ground).
    #[error("invalid drone {index} (`{name}`), field `{field}`: {reason}")]
    InvalidDrone {
        /// Index of the drone in the list given to [`crate::World::new`].
        index: usize,
        /// Its name as given.
        name: String,
        /// The offending field of [`crate::DroneSpec`].
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// [`crate::World::step`] got a command slice whose length is not the number of drones.
    #[error("expected {expected} rc commands (one per drone), got {got}")]
    CommandCount {
        /// Number of drones.
        expected: usize,
        /// Length of the slice given.
        got: usize,
    },
    /// The step length is NaN, infinite, zero or negative.
    #[error("step length dt must be finite and > 0, got {0}")]
    InvalidDt(f64),
    /// The step would need more sub-steps than [`crate::MAX_SUBSTEPS`] (dt far too long for the
    /// configured `max_substep`); refused rather than appearing to hang.
    #[error("dt = {dt} s needs {substeps} sub-steps of at most {max_substep} s (limit {limit})")]
    TooManySubsteps {
        /// The requested step length, seconds.
        dt: f64,
        /// The configured sub-step bound, seconds.
        max_substep: f64,
        /// Sub-steps it would take.
        substeps: f64,
        /// [`crate::MAX_SUBSTEPS`].
        limit: usize,
    },
    /// Integration produced a non-finite state (only conceivable after an absurdly long flight);
    /// the step was not applied.
    #[error("drone {0}: integration produced a non-finite state; step not applied")]
    NonFiniteState(usize),
}

impl From<CameraError> for WorldError {
    fn from(e: CameraError) -> Self {
        Self::Camera(e)
    }
}

impl WorldError {
    /// Shorthand for [`WorldError::InvalidConfig`].
    pub(crate) fn config(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::InvalidConfig { field: field.into(), reason: reason.into() }
    }
}
