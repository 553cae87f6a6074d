//! One robot's estimation pipeline per frame: screen and localize every box, gate and associate
//! against the prediction, update the filter, track observability (paper Sec. II-C and II-D).
//!
//! `Estimator::step` never panics and never lets a NaN into the state: bad boxes are counted
//! per reason, an update that would produce non-finite numbers is not applied, and loss of
//! positive definiteness of P is reported in the output.

use crate::camera::{CameraConfig, CameraError, PinholeCamera};
use crate::filter::{
    ConstantVelocity, FilterConfig, FilterError, GaussianState, Measurements, Posterior, Predictor,
    UpdateKind,
};
use crate::gating::{Association, Associator, Gate, GateConfig, MahalanobisGate};
use crate::initiation::{self, TrackInit};
use crate::linalg::spectral_norm_sym6;
use crate::localization::{
    BoxLocalizer, BoxObservation, Candidate, LocalizationConfig, LocalizationError, Localizer,
};
use crate::observability::ObservabilityQuality;
use crate::range::RangeError;
use crate::rejection::{Rejection, Rejections};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Everything the estimator needs; every default is the paper's (Sec. IV).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// The camera.
    pub camera: CameraConfig,
    /// Box → position.
    pub localization: LocalizationConfig,
    /// The Kalman filter.
    pub filter: FilterConfig,
    /// Gating.
    pub gate: GateConfig,
    /// Where the filter's first belief comes from (`"prior"` or `"first_detection"`).
    pub init: TrackInit,
}

/// Why an estimator cannot be built from a configuration. The message is the field's path
/// below `[estimator]` (`filter.q_pos must be …`); the inner error is no `source`, since the
/// message holds it already and an error chain would print it twice.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Camera section.
    #[error("camera.{0}")]
    Camera(CameraError),
    /// Localization section.
    #[error("localization.{0}")]
    Localization(LocalizationError),
    /// Filter section.
    #[error("filter.{0}")]
    Filter(FilterError),
    /// Gate section.
    #[error("gate.{0}")]
    Gate(RangeError),
}

/// `From` for each section's error, so that `?` wraps it in its section.
macro_rules! section_error {
    ($($variant:ident($error:ty)),*) => {$(
        impl From<$error> for ConfigError {
            fn from(e: $error) -> Self {
                Self::$variant(e)
            }
        }
    )*};
}
section_error!(
    Camera(CameraError),
    Localization(LocalizationError),
    Filter(FilterError),
    Gate(RangeError)
);

/// Why a step was refused (the estimator is left unchanged).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The time stamp is NaN or infinite.
    #[error("time stamp is not finite")]
    NonFiniteTime,
    /// The time stamp is earlier than the previous step's.
    #[error("time went backwards: {now} s after {previous} s")]
    TimeWentBackwards {
        /// Previous step's time.
        previous: f64,
        /// This step's time.
        now: f64,
    },
}

/// The inputs of step k.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// t_k, seconds.
    pub t: f64,
    /// Camera→world rotation R_WC at the frame (from VIO attitude and the camera mount).
    pub r_wc: Rotation3<f64>,
    /// y_vel = v − v_ref in W, if VIO delivered one.
    pub velocity: Option<Vector3<f64>>,
    /// The frame's detections.
    pub boxes: &'a [BoxObservation],
}

/// What step k produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// Step index k (0 for the first frame).
    pub k: u64,
    /// T_s used in F (0 where there is no prediction: k = 0, and every step before the filter
    /// runs under `init = "first_detection"`).
    pub dt: f64,
    /// The belief after the update, (x̂_k, P_k).
    pub state: GaussianState,
    /// ‖P_k‖₂.
    pub p_norm2: f64,
    /// Index of the associated box, `None` for a missed measurement (β_k = 1).
    pub accepted: Option<usize>,
    /// Normalised innovation squared of the accepted position.
    pub nis: Option<f64>,
    /// Tr(W_AD\[n\]) / Tr(W_SD\[n\]) after this step.
    pub obs_ratio: f64,
    /// Whether P_k is positive definite.
    pub positive_definite: bool,
    /// Whether a velocity measurement was applied (false when missing or non-finite).
    pub velocity_applied: bool,
    /// Rejected boxes of this step, per reason.
    pub rejections: Rejections,
}

/// The per-robot estimator (paper Fig. 2's perception module after the detector).
#[derive(Debug, Clone)]
pub struct Estimator {
    localizer: BoxLocalizer,
    predictor: ConstantVelocity,
    update: UpdateKind,
    r_vel: Matrix3<f64>,
    min_dt: f64,
    tau: f64,
    max_candidates: usize,
    association: Association,
    state: GaussianState,
    /// Whether the filter runs: from the start under [`TrackInit::Prior`], from the first
    /// valid landmark box under [`TrackInit::FirstDetection`].
    running: bool,
    last_t: Option<f64>,
    k: u64,
    observability: ObservabilityQuality,
    totals: Rejections,
    missed: u64,
    not_positive_definite: u64,
}

impl Estimator {
    /// Builds an estimator, validating the configuration.
    pub fn new(cfg: &EstimatorConfig) -> Result<Self, ConfigError> {
        let camera = PinholeCamera::new(&cfg.camera)?;
        let localizer = BoxLocalizer::new(camera, &cfg.localization)?;
        cfg.filter.validate()?;
        cfg.gate.validate()?;
        Ok(Self {
            localizer,
            predictor: ConstantVelocity {
                q_pos: cfg.filter.q_pos,
                q_vel: cfg.filter.q_vel,
                scale_with_dt: cfg.filter.q_scale_with_dt,
            },
            update: cfg.filter.update,
            r_vel: Matrix3::identity() * cfg.filter.r_vel,
            min_dt: cfg.filter.min_dt,
            tau: cfg.gate.tau,
            max_candidates: cfg.gate.max_candidates,
            association: cfg.gate.association,
            state: cfg.filter.initial_state(),
            running: cfg.init == TrackInit::Prior,
            last_t: None,
            k: 0,
            observability: ObservabilityQuality::new(),
            totals: Rejections::default(),
            missed: 0,
            not_positive_definite: 0,
        })
    }

    /// The current belief: (x̂_{0|−1}, P_{0|−1}) before the first step.
    pub fn state(&self) -> &GaussianState {
        &self.state
    }

    /// The localizer (camera and object model).
    pub fn localizer(&self) -> &BoxLocalizer {
        &self.localizer
    }

    /// Number of steps taken.
    pub fn steps(&self) -> u64 {
        self.k
    }

    /// Rejected boxes over all steps, per reason.
    pub fn total_rejections(&self) -> &Rejections {
        &self.totals
    }

    /// Steps without an associated position (β_k = 1).
    pub fn missed_measurements(&self) -> u64 {
        self.missed
    }

    /// Whether the filter runs (under `first_detection`, not before the first valid box).
    pub fn running(&self) -> bool {
        self.running
    }

    /// Steps after which P was not positive definite.
    pub fn not_positive_definite(&self) -> u64 {
        self.not_positive_definite
    }

    /// Runs step k: predict (not before the first frame), gate and associate, update.
    pub fn step(&mut self, input: &StepInput<'_>) -> Result<StepOutput, StepError> {
        if !input.t.is_finite() {
            return Err(StepError::NonFiniteTime);
        }
        if let Some(previous) = self.last_t
            && input.t < previous
        {
            return Err(StepError::TimeWentBackwards { previous, now: input.t });
        }
        if !self.running {
            return Ok(self.wait_for_fix(input));
        }
        let (prior, dt) = match self.last_t {
            None => (self.state, 0.0),
            Some(previous) => {
                let dt = (input.t - previous).max(self.min_dt);
                (self.predictor.predict(&self.state, dt), dt)
            }
        };

        let mut rejections = Rejections::default();
        let chosen = self.associate(&prior, input, &mut rejections);
        let position = chosen.map(|(c, conf)| (c.position, self.localizer.r_pos(conf)));
        let velocity =
            input.velocity.filter(|v| v.iter().all(|x| x.is_finite())).map(|v| (v, self.r_vel));
        let measurements = Measurements { position, velocity };
        let post = self.update(&prior, &measurements);

        let obs_ratio = self.observability.step(dt, post.position_applied);
        let positive_definite = post.state.is_positive_definite();
        self.state = post.state;
        self.last_t = Some(input.t);
        self.totals.add(&rejections);
        self.missed += u64::from(!post.position_applied);
        self.not_positive_definite += u64::from(!positive_definite);
        let out = StepOutput {
            k: self.k,
            dt,
            state: post.state,
            p_norm2: spectral_norm_sym6(&post.state.p),
            accepted: if post.position_applied { chosen.map(|(c, _)| c.index) } else { None },
            nis: post.nis,
            obs_ratio,
            positive_definite,
            velocity_applied: post.velocity_applied,
            rejections,
        };
        self.k += 1;
        Ok(out)
    }

    /// The configured updater's posterior.
    fn update(&self, prior: &GaussianState, measurements: &Measurements) -> Posterior {
        self.update.update(prior, measurements)
    }

    /// A step before the filter runs (`first_detection`): the most confident valid landmark
    /// box, if any, starts the track (no prediction, no gate); otherwise the belief stays the
    /// prior and the step is a missed measurement. A velocity measurement of the starting frame
    /// is applied to the new belief, so that frame is the filter's k = 0.
    fn wait_for_fix(&mut self, input: &StepInput<'_>) -> StepOutput {
        // The elapsed time still counts for the observability of the measurements.
        let elapsed = self.last_t.map_or(0.0, |previous| (input.t - previous).max(self.min_dt));
        let mut rejections = Rejections::default();
        let examined = input.boxes.len().min(self.max_candidates);
        let candidates = input.boxes[..examined].iter().enumerate().filter_map(|(index, b)| {
            let c = self.localizer.candidate(index, b, &input.r_wc, &mut rejections)?;
            Some((c, b.conf))
        });
        let fix = initiation::first_fix(candidates);
        rejections.count_n(Rejection::OverCapacity, (input.boxes.len() - examined) as u64);
        let mut velocity_applied = false;
        if let Some((c, conf)) = fix {
            let started =
                initiation::from_detection(&self.state, &c.position, &self.localizer.r_pos(conf));
            let velocity =
                input.velocity.filter(|v| v.iter().all(|x| x.is_finite())).map(|v| (v, self.r_vel));
            let measurements = Measurements { position: None, velocity };
            let post = self.update(&started, &measurements);
            self.state = post.state;
            velocity_applied = post.velocity_applied;
            self.running = true;
        }
        let obs_ratio = self.observability.step(elapsed, fix.is_some());
        let positive_definite = self.state.is_positive_definite();
        self.last_t = Some(input.t);
        self.totals.add(&rejections);
        self.missed += u64::from(fix.is_none());
        self.not_positive_definite += u64::from(!positive_definite);
        let out = StepOutput {
            k: self.k,
            dt: 0.0,
            state: self.state,
            p_norm2: spectral_norm_sym6(&self.state.p),
            accepted: fix.map(|(c, _)| c.index),
            nis: None,
            obs_ratio,
            positive_definite,
            velocity_applied,
            rejections,
        };
        self.k += 1;
        out
    }

    /// Screens, localizes and gates every box against the prior; returns the associated
    /// candidate and its confidence.
    fn associate(
        &self,
        prior: &GaussianState,
        input: &StepInput<'_>,
        rejections: &mut Rejections,
    ) -> Option<(Candidate, f64)> {
        let gate = MahalanobisGate::new(prior, &self.localizer.r_const(), self.tau);
        let mut chooser = self.association.associator();
        let examined = input.boxes.len().min(self.max_candidates);
        for (index, b) in input.boxes[..examined].iter().enumerate() {
            let Some(c) = self.localizer.candidate(index, b, &input.r_wc, rejections) else {
                continue;
            };
            match gate.distance2(&c) {
                Some(d2) if gate.admits(d2) => chooser.offer(c, d2, b.conf),
                _ => rejections.count(Rejection::GatedOut),
            }
        }
        rejections.count_n(Rejection::OverCapacity, (input.boxes.len() - examined) as u64);
        chooser.chosen().map(|(c, _)| (c, input.boxes[c.index].conf))
    }
}
