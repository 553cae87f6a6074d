//! The oracle camera: a stand-in for the learned detector that projects the known objects
//! through the pinhole model and perturbs the boxes.
//!
//! Geometry (eq. camera_model_pinhole_2): an object at world position o seen from a drone at p
//! with camera→world rotation R_WC lies at p_C = R_WCᵀ (o − p) in the camera frame. Its box has
//! centre π(p_C) and size w = f_x W / z_C, h = f_y H / z_C: exactly what the agent's
//! localization (eq. rel_localization, eq. unc_localization) inverts with z_C = f_x W / w and
//! p = −R_WC z_C [x̄, ȳ, 1]ᵀ, so a noise-free box gives back the true relative position.
//!
//! Boxes are not clipped to the image: a box whose centre is inside but whose extent is not
//! keeps its full size (the depth the agent infers stays unbiased).

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_protocol::Detection;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::WorldError;
use crate::check::{non_negative, unit_interval, within};
use crate::noise::BoxDraws;
use advswarm_agent::range::Range;

/// How the oracle draws a box's confidence; the result is clamped to [0, 1].
///
/// TOML: `confidence = { kind = "uniform", low = 0.75, high = 0.95 }`,
/// `{ kind = "constant", value = 0.9 }` or `{ kind = "normal", mean = 0.85, std = 0.05 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConfidenceModel {
    /// Uniform in [low, high].
    Uniform {
        /// Lower bound, in [0, 1].
        low: f64,
        /// Upper bound, in [low, 1].
        high: f64,
    },
    /// Always the same value.
    Constant {
        /// The confidence, in [0, 1].
        value: f64,
    },
    /// Gaussian, clamped to [0, 1].
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation, ≥ 0.
        std: f64,
    },
}

impl Default for ConfidenceModel {
    fn default() -> Self {
        Self::Uniform { low: 0.75, high: 0.95 }
    }
}

impl ConfidenceModel {
    /// The confidence for a uniform draw `u` in [0, 1) and a standard normal draw `n` (both are
    /// always drawn, so the model choice does not shift the other random numbers).
    pub fn value(&self, u: f64, n: f64) -> f64 {
        let c = match *self {
            Self::Uniform { low, high } => low + (high - low) * u,
            Self::Constant { value } => value,
            Self::Normal { mean, std } => mean + std * n,
        };
        c.clamp(0.0, 1.0)
    }

    fn validate(&self) -> Result<(), WorldError> {
        match *self {
            Self::Uniform { low, high } => {
                unit_interval("oracle.confidence.low", low)?;
                unit_interval("oracle.confidence.high", high)?;
                if high < low {
                    return Err(WorldError::config(
                        "oracle.confidence.high",
                        format!("must be >= low ({low}), got {high}"),
                    ));
                }
            }
            Self::Constant { value } => {
                unit_interval("oracle.confidence.value", value)?;
            }
            Self::Normal { mean, std } => {
                within("oracle.confidence.mean", mean, Range::closed(-10.0, 10.0))?;
                within("oracle.confidence.std", std, Range::closed(0.0, 10.0))?;
            }
        }
        Ok(())
    }
}

/// The oracle camera's objects, noise and visibility rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleConfig {
    /// Class id of the landmark boxes (81, jackal-UGV).
    pub landmark_class: u16,
    /// Landmark width and height [W, H], m ([0.47, 0.28]).
    pub landmark_size: [f64; 2],
    /// Whether the other drones are reported too (true).
    pub detect_drones: bool,
    /// Class id of the drone boxes (80).
    pub drone_class: u16,
    /// Drone width and height [W, H], m ([0.175, 0.041]).
    pub drone_size: [f64; 2],
    /// Probability that a visible object yields a box (1.0); a miss gives no box.
    pub p_detect: f64,
    /// Standard deviation of the Gaussian noise on each box-centre coordinate, pixels (1.0).
    pub centre_sigma_px: f64,
    /// Standard deviation of the relative size noise, w ← w (1 + σ ξ_w), h ← h (1 + σ ξ_h) with
    /// independent ξ (0.01 = 1 %). A box whose noisy size is not positive is dropped.
    pub size_sigma_rel: f64,
    /// How the confidence is drawn (uniform in [0.75, 0.95]).
    pub confidence: ConfidenceModel,
    /// Nearest visible depth z_C along the optical axis, m (0.1): nearer or behind, no box.
    pub min_depth: f64,
    /// Farthest visible depth z_C, m (15).
    pub max_depth: f64,
    /// The noisy box centre must lie at least this far inside the image border, pixels (0).
    pub fov_margin_px: f64,
    /// Whether nearer drones occlude the landmark (true).
    pub occlusion: bool,
    /// The landmark box is dropped when more than this fraction of its area is covered by the
    /// (noise-free) box of a single nearer drone (0.5).
    pub occlusion_threshold: f64,
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self {
            landmark_class: 81,
            landmark_size: [0.47, 0.28],
            detect_drones: true,
            drone_class: 80,
            drone_size: [0.175, 0.041],
            p_detect: 1.0,
            centre_sigma_px: 1.0,
            size_sigma_rel: 0.01,
            confidence: ConfidenceModel::default(),
            min_depth: 0.1,
            max_depth: 15.0,
            fov_margin_px: 0.0,
            occlusion: true,
            occlusion_threshold: 0.5,
        }
    }
}

impl OracleConfig {
    pub(crate) fn validate(&self, camera: &CameraConfig) -> Result<(), WorldError> {
        let size = Range::left_open(0.0, 100.0).unit("m");
        within("oracle.landmark_size[0]", self.landmark_size[0], size)?;
        within("oracle.landmark_size[1]", self.landmark_size[1], size)?;
        within("oracle.drone_size[0]", self.drone_size[0], size)?;
        within("oracle.drone_size[1]", self.drone_size[1], size)?;
        unit_interval("oracle.p_detect", self.p_detect)?;
        within("oracle.centre_sigma_px", self.centre_sigma_px, Range::closed(0.0, 1e4).unit("px"))?;
        within("oracle.size_sigma_rel", self.size_sigma_rel, Range::closed(0.0, 10.0))?;
        self.confidence.validate()?;
        let depth = Range::left_open(0.0, 1e6).unit("m");
        let min = within("oracle.min_depth", self.min_depth, depth)?;
        let max = within("oracle.max_depth", self.max_depth, depth)?;
        if max <= min {
            return Err(WorldError::config(
                "oracle.max_depth",
                format!("must be > min_depth ({min}), got {max}"),
            ));
        }
        let margin = non_negative("oracle.fov_margin_px", self.fov_margin_px)?;
        if 2.0 * margin >= f64::from(camera.width.min(camera.height)) {
            return Err(WorldError::config(
                "oracle.fov_margin_px",
                format!("leaves no visible image area, got {margin}"),
            ));
        }
        unit_interval("oracle.occlusion_threshold", self.occlusion_threshold)?;
        Ok(())
    }
}

/// A noise-free projected box.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Projected {
    x: f64,
    y: f64,
    w: f64,
    h: f64,
    /// z_C, m.
    depth: f64,
}

impl Projected {
    fn area(&self) -> f64 {
        self.w * self.h
    }

    /// Area of the intersection with another box, pixels².
    fn overlap(&self, other: &Self) -> f64 {
        let ix = (self.x + self.w / 2.0).min(other.x + other.w / 2.0)
            - (self.x - self.w / 2.0).max(other.x - other.w / 2.0);
        let iy = (self.y + self.h / 2.0).min(other.y + other.h / 2.0)
            - (self.y - self.h / 2.0).max(other.y - other.h / 2.0);
        ix.max(0.0) * iy.max(0.0)
    }
}

/// The oracle camera of one world: validated configuration plus the shared pinhole camera.
#[derive(Debug, Clone)]
pub(crate) struct Oracle {
    cfg: OracleConfig,
    camera: PinholeCamera,
}

impl Oracle {
    pub(crate) fn new(cfg: &OracleConfig, camera: PinholeCamera) -> Self {
        Self { cfg: cfg.clone(), camera }
    }

    /// Projects an object of physical size `size` at camera-frame position `p_c`; `None` when it
    /// is not farther than `min_depth` in front of the camera.
    fn project(&self, p_c: &Vector3<f64>, size: [f64; 2]) -> Option<Projected> {
        if p_c.z <= self.cfg.min_depth {
            return None;
        }
        let (x, y) = self.camera.project(p_c)?;
        let w = self.camera.fx * size[0] / p_c.z;
        let h = self.camera.fy * size[1] / p_c.z;
        Some(Projected { x, y, w, h, depth: p_c.z })
    }

    /// The detector's output for a visible box and this box's random draws, or `None` for a
    /// miss, a degenerate noisy size, a centre outside the image (with margin) or a depth beyond
    /// `max_depth`.
    fn observe(&self, b: &Projected, class: u16, d: &BoxDraws) -> Option<Detection> {
        let c = &self.cfg;
        // u ∈ [0, 1): p_detect = 1 always detects, p_detect = 0 never.
        if b.depth > c.max_depth || d.detect >= c.p_detect {
            return None;
        }
        let x = b.x + c.centre_sigma_px * d.x;
        let y = b.y + c.centre_sigma_px * d.y;
        let w = b.w * (1.0 + c.size_sigma_rel * d.w);
        let h = b.h * (1.0 + c.size_sigma_rel * d.h);
        let m = c.fov_margin_px;
        // The visibility test uses the reported centre so that every emitted box satisfies the
        // agent's "centre inside the image" screen, as a real detector's boxes do.
        let inside =
            (m..=self.camera.width - m).contains(&x) && (m..=self.camera.height - m).contains(&y);
        (inside && w > 0.0 && h > 0.0).then(|| Detection {
            class,
            conf: c.confidence.value(d.conf_u, d.conf_n),
            xywh: [x, y, w, h],
        })
    }

    /// The boxes drone `me` sees: the landmark (at the world origin) first, then the other drones
    /// by index. `positions` are all drones' positions in W, `r_wc` drone `me`'s true camera→world
    /// rotation. `draws` yields one [`BoxDraws`] per potential box (landmark, then each other
    /// drone in index order), consumed whether or not a box results so that the random streams
    /// stay aligned across configurations.
    pub(crate) fn detect(
        &self,
        me: usize,
        positions: &[Vector3<f64>],
        r_wc: &Rotation3<f64>,
        mut draws: impl FnMut() -> BoxDraws,
    ) -> Vec<Detection> {
        let c = &self.cfg;
        let p_me = positions[me];
        let r_cw = r_wc.inverse();
        let landmark = self.project(&(r_cw * -p_me), c.landmark_size);
        let drones: Vec<Option<Projected>> = positions
            .iter()
            .enumerate()
            .map(
                |(j, p)| {
                    if j == me { None } else { self.project(&(r_cw * (p - p_me)), c.drone_size) }
                },
            )
            .collect();

        let mut out = Vec::with_capacity(positions.len());
        let d = draws();
        if let Some(lm) = landmark.filter(|lm| !self.occluded(lm, &drones))
            && let Some(det) = self.observe(&lm, c.landmark_class, &d)
        {
            out.push(det);
        }
        for (j, b) in drones.iter().enumerate() {
            if j == me {
                continue;
            }
            let d = draws();
            if c.detect_drones
                && let Some(b) = b
                && let Some(det) = self.observe(b, c.drone_class, &d)
            {
                out.push(det);
            }
        }
        out
    }

    /// Whether a single nearer drone's noise-free box covers more than the threshold fraction of
    /// the landmark's area. Taking the largest single cover (not the union) keeps it simple and
    /// order-independent; drones outside the image still occlude what they cover.
    fn occluded(&self, landmark: &Projected, drones: &[Option<Projected>]) -> bool {
        if !self.cfg.occlusion {
            return false;
        }
        let area = landmark.area();
        drones
            .iter()
            .flatten()
            .filter(|d| d.depth < landmark.depth)
            .any(|d| area > 0.0 && d.overlap(landmark) / area > self.cfg.occlusion_threshold)
    }
}
