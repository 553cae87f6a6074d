//! Bounding box → relative position of the robot w.r.t. the landmark (paper Sec. II-C,
//! eq. rel_localization and eq. unc_localization), with its uncertainty R_pos(pr).
//!
//! Sign: eq. camera_model_pinhole_2 defines [x_C, y_C, z_C]ᵀ = −R_CW p_i, so the robot minus
//! landmark position is p_i = −R_WC · z_C · [x̄, ȳ, 1]ᵀ. eq. rel_localization prints it without
//! the minus; the reference code has it. We follow eq. camera_model_pinhole_2.

use crate::camera::PinholeCamera;
use crate::range::{Range, RangeError, count};
use crate::rejection::{Rejection, Rejections};
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// One detector output: class id, confidence and box (centre x, centre y, width, height) in pixels.
///
/// The class is signed so that a corrupt negative id is counted as unknown, not a parse failure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxObservation {
    /// Class id (COCO 0–79, 80 drone, 81 jackal-UGV in the reference class map).
    pub class: i64,
    /// Detector confidence pr, expected in [0, 1].
    pub conf: f64,
    /// Box centre x, centre y, width, height in pixels.
    pub xywh: [f64; 4],
}

/// Which depth model turns a box into a range.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DepthModel {
    /// The paper's eq. unc_localization: z_C = f_x W_obj / w_I and
    /// R_pos = ((1 − pr) ε̄ + ε_) I3.
    #[default]
    Paper,
    /// The reference code (TelloSwarm): the object's extent rotated into the camera frame,
    /// depth = min(f_x W'/w_I, f_y H'/h_I), and R_pos = (1 − pr) ε̄ I3 + ε_ 𝟙𝟙ᵀ
    /// (ε_ also off the diagonal).
    Reference,
}

/// Known physical size of a class, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSize {
    /// Class id.
    pub class: u32,
    /// Width W_obj (horizontal extent facing the camera), metres.
    pub width: f64,
    /// Height H_obj, metres.
    pub height: f64,
}

/// Configuration of the localizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizationConfig {
    /// Depth and covariance model.
    pub model: DepthModel,
    /// The landmark class that feeds the filter (81, jackal-UGV).
    pub target_class: u32,
    /// Number of classes in the detector's class map; ids outside [0, classes) are unknown.
    pub classes: u32,
    /// ε̄ of eq. unc_localization_cov.
    pub eps_bar: f64,
    /// ε_ of eq. unc_localization_cov.
    pub eps_low: f64,
    /// Physical sizes per class (the target class must have one).
    pub object_sizes: Vec<ObjectSize>,
}

impl Default for LocalizationConfig {
    fn default() -> Self {
        Self {
            model: DepthModel::Paper,
            target_class: 81,
            classes: 82,
            eps_bar: 0.4,
            eps_low: 0.01,
            object_sizes: vec![
                ObjectSize { class: 80, width: 0.175, height: 0.041 },
                ObjectSize { class: 81, width: 0.47, height: 0.28 },
            ],
        }
    }
}

/// Why a localization configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocalizationError {
    /// The target class has no entry in `object_sizes`.
    #[error("object_sizes: target class {0} has no size")]
    MissingTargetSize(u32),
    /// ε̄, ε_, the class count or an object size is out of its range (ε_ = 0 would make R_pos
    /// singular at pr = 1).
    #[error(transparent)]
    Range(#[from] RangeError),
    /// The target class is outside the class map.
    #[error("target_class {target} is outside the class map of {classes} classes")]
    TargetOutsideClassMap {
        /// Target class.
        target: u32,
        /// Size of the class map.
        classes: u32,
    },
}

/// A relative-position candidate from one box: p_o of eq. mahalanobis_dist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Index of the box in the frame's detections.
    pub index: usize,
    /// Robot minus landmark, world frame, metres.
    pub position: Vector3<f64>,
    /// The isotropic part r(pr) of R_pos(pr) = r(pr) I3 + R_const.
    pub r_iso: f64,
}

/// Turns one validated box into a relative position. Swappable (paper vs reference depth).
pub trait Localizer {
    /// Localizes a box whose numbers are finite and whose class is the target; `None` when the
    /// geometry gives no finite position.
    fn localize(
        &self,
        index: usize,
        b: &BoxObservation,
        r_wc: &Rotation3<f64>,
    ) -> Option<Candidate>;

    /// The pr-independent part R_const of R_pos.
    fn r_const(&self) -> Matrix3<f64>;

    /// The full R_pos(pr) = r(pr) I3 + R_const.
    fn r_pos(&self, conf: f64) -> Matrix3<f64>;
}

/// The validated localizer of a configuration: box checks plus the chosen depth model.
#[derive(Debug, Clone)]
pub struct BoxLocalizer {
    camera: PinholeCamera,
    model: DepthModel,
    target_class: i64,
    classes: i64,
    target_width: f64,
    target_height: f64,
    eps_bar: f64,
    eps_low: f64,
}

impl BoxLocalizer {
    /// Builds the localizer, checking the configuration.
    pub fn new(camera: PinholeCamera, cfg: &LocalizationConfig) -> Result<Self, LocalizationError> {
        // Class ids travel as u16 on the wire.
        count("classes", cfg.classes, 1, 65_536)?;
        if cfg.target_class >= cfg.classes {
            return Err(LocalizationError::TargetOutsideClassMap {
                target: cfg.target_class,
                classes: cfg.classes,
            });
        }
        // Covariances in m²: anything beyond 10⁴ m² (100 m standard deviation) is a typo.
        Range::closed(0.0, 1e4).unit("m²").check("eps_bar", cfg.eps_bar)?;
        Range::left_open(0.0, 1e4).unit("m²").check("eps_low", cfg.eps_low)?;
        let size = Range::left_open(0.0, 100.0).unit("m");
        for (i, s) in cfg.object_sizes.iter().enumerate() {
            size.check(format!("object_sizes[{i}].width"), s.width)?;
            size.check(format!("object_sizes[{i}].height"), s.height)?;
        }
        let size = cfg
            .object_sizes
            .iter()
            .find(|s| s.class == cfg.target_class)
            .ok_or(LocalizationError::MissingTargetSize(cfg.target_class))?;
        Ok(Self {
            camera,
            model: cfg.model,
            target_class: i64::from(cfg.target_class),
            classes: i64::from(cfg.classes),
            target_width: size.width,
            target_height: size.height,
            eps_bar: cfg.eps_bar,
            eps_low: cfg.eps_low,
        })
    }

    /// The camera this localizer projects through.
    pub fn camera(&self) -> &PinholeCamera {
        &self.camera
    }

    /// Checks a box before localization. Order of checks (the first failing one is counted):
    /// non-finite numbers, unknown class, other (non-target) class, confidence outside [0, 1],
    /// non-positive size, centre outside the image.
    pub fn screen(&self, b: &BoxObservation) -> Result<(), Rejection> {
        if !b.conf.is_finite() || !b.xywh.iter().all(|v| v.is_finite()) {
            return Err(Rejection::NonFinite);
        }
        if b.class < 0 || b.class >= self.classes {
            return Err(Rejection::UnknownClass);
        }
        if b.class != self.target_class {
            return Err(Rejection::OtherClass);
        }
        if !(0.0..=1.0).contains(&b.conf) {
            return Err(Rejection::ConfidenceOutOfRange);
        }
        let [x, y, w, h] = b.xywh;
        if !(w > 0.0 && h > 0.0) {
            return Err(Rejection::NonPositiveSize);
        }
        if !self.camera.contains(x, y) {
            return Err(Rejection::CentreOutsideImage);
        }
        Ok(())
    }

    /// Screens and localizes one box, counting the reason when it is rejected.
    #[inline]
    pub fn candidate(
        &self,
        index: usize,
        b: &BoxObservation,
        r_wc: &Rotation3<f64>,
        rejections: &mut Rejections,
    ) -> Option<Candidate> {
        match self.screen(b) {
            Err(reason) => {
                rejections.count(reason);
                None
            }
            Ok(()) => {
                let c = self.localize(index, b, r_wc);
                if c.is_none() {
                    rejections.count(Rejection::NonFinite);
                }
                c
            }
        }
    }

    /// The isotropic part r(pr) of R_pos(pr), eq. unc_localization_cov.
    #[inline]
    pub fn r_iso(&self, conf: f64) -> f64 {
        match self.model {
            DepthModel::Paper => (1.0 - conf) * self.eps_bar + self.eps_low,
            DepthModel::Reference => (1.0 - conf) * self.eps_bar,
        }
    }

    /// Depth z_C along the optical axis for a box of width w and height h (pixels).
    #[inline]
    fn depth(&self, w: f64, h: f64, r_wc: &Rotation3<f64>) -> f64 {
        match self.model {
            DepthModel::Paper => self.camera.fx * self.target_width / w,
            DepthModel::Reference => {
                // The landmark modelled as a W×W×H box upright in W; its axis-aligned extent in C
                // is |R_CW| [W, W, H]ᵀ, whose x and y give the apparent width and height.
                let r_cw = r_wc.matrix().transpose();
                let ext = r_cw.abs()
                    * Vector3::new(self.target_width, self.target_width, self.target_height);
                (self.camera.fx * ext.x / w).min(self.camera.fy * ext.y / h)
            }
        }
    }
}

impl Localizer for BoxLocalizer {
    #[inline]
    fn localize(
        &self,
        index: usize,
        b: &BoxObservation,
        r_wc: &Rotation3<f64>,
    ) -> Option<Candidate> {
        let [x, y, w, h] = b.xywh;
        let (xb, yb) = self.camera.normalise(x, y);
        let z = self.depth(w, h, r_wc);
        // eq. unc_localization with the sign of eq. camera_model_pinhole_2.
        let position = -(r_wc * Vector3::new(xb, yb, 1.0)) * z;
        let r_iso = self.r_iso(b.conf);
        (position.iter().all(|v| v.is_finite()) && z > 0.0).then_some(Candidate {
            index,
            position,
            r_iso,
        })
    }

    fn r_const(&self) -> Matrix3<f64> {
        match self.model {
            DepthModel::Paper => Matrix3::zeros(),
            DepthModel::Reference => Matrix3::repeat(self.eps_low),
        }
    }

    fn r_pos(&self, conf: f64) -> Matrix3<f64> {
        Matrix3::identity() * self.r_iso(conf) + self.r_const()
    }
}
