//! Pinhole camera model and the frames it lives in (paper Fig. 3, eq. camera_model_pinhole_2).
//!
//! Frames (DESIGN.md "Conventions"): world W is FLU with z up, body B is FLU (x forward, y left,
//! z up), camera C is the optical frame (x right, y down, z forward). `r_bc` maps camera
//! coordinates into body coordinates; the camera→world rotation of a frame is `R_WB · R_BC`.

use crate::range::{Range, RangeError, count};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The reference configuration's camera pitch: 11° below the body's x axis.
pub const REFERENCE_PITCH_DOWN_DEG: f64 = 11.0;

/// Intrinsics and mounting of a calibrated pinhole camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Downward pitch of the optical axis relative to the body x axis, degrees (config boundary only).
    pub pitch_down_deg: f64,
}

impl Default for CameraConfig {
    /// The reference code's calibrated 640×480 Tello camera, pitched 11° down (DESIGN.md).
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 616.6350942,
            fy: 616.51675477,
            cx: 312.89515447,
            cy: 238.21955117,
            pitch_down_deg: REFERENCE_PITCH_DOWN_DEG,
        }
    }
}

/// Why a camera configuration cannot be used: the field (below the camera's section), its range
/// and its value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// An image size, focal length, principal point or pitch is out of its range.
    #[error(transparent)]
    Range(#[from] RangeError),
}

/// Largest image side accepted, px (a 16K frame).
pub const MAX_IMAGE_SIDE_PX: u32 = 16_384;

/// A validated pinhole camera: intrinsics plus the camera→body rotation `R_BC`.
#[derive(Debug, Clone, PartialEq)]
pub struct PinholeCamera {
    /// Image width in pixels.
    pub width: f64,
    /// Image height in pixels.
    pub height: f64,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Camera→body rotation (maps C coordinates into B coordinates).
    pub r_bc: Rotation3<f64>,
}

/// The camera→body rotation of a forward-looking optical frame with no tilt:
/// C's z (forward) is B's x, C's x (right) is B's −y, C's y (down) is B's −z.
pub fn optical_to_body() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ))
}

impl PinholeCamera {
    /// Builds a camera from its configuration, checking every field's range.
    pub fn new(cfg: &CameraConfig) -> Result<Self, CameraError> {
        count("width", cfg.width, 1, MAX_IMAGE_SIDE_PX)?;
        count("height", cfg.height, 1, MAX_IMAGE_SIDE_PX)?;
        let focal = Range::left_open(0.0, 1e6).unit("px");
        focal.check("fx", cfg.fx)?;
        focal.check("fy", cfg.fy)?;
        // The principal point may lie off the image (a cropped sensor), only not at infinity.
        Range::finite().unit("px").check("cx", cfg.cx)?;
        Range::finite().unit("px").check("cy", cfg.cy)?;
        // Beyond ±90° the camera would look backwards over the drone.
        Range::closed(-90.0, 90.0).unit("degrees").check("pitch_down_deg", cfg.pitch_down_deg)?;
        // Pitching the nose down is a positive rotation about the body's y (left) axis in FLU.
        let pitch = Rotation3::from_axis_angle(&Vector3::y_axis(), cfg.pitch_down_deg.to_radians());
        Ok(Self {
            width: f64::from(cfg.width),
            height: f64::from(cfg.height),
            fx: cfg.fx,
            fy: cfg.fy,
            cx: cfg.cx,
            cy: cfg.cy,
            r_bc: pitch * optical_to_body(),
        })
    }

    /// The reference camera (640×480, 11° down).
    pub fn reference() -> Self {
        // The default configuration is valid by construction.
        match Self::new(&CameraConfig::default()) {
            Ok(cam) => cam,
            Err(_) => unreachable!("the reference camera configuration is valid"),
        }
    }

    /// The same lens and sensor read out at another resolution (a Tello streams 960×720; the
    /// paper calibrated at 640×480): focal lengths and principal point scale with the image,
    /// pixel centres at integer + ½ as in eq. camera_model_pinhole_2. Only a whole-sensor
    /// rescale is a rescale: another aspect ratio would be a crop, and is refused.
    pub fn scaled(&self, width: u32, height: u32) -> Result<Self, CameraError> {
        count("width", width, 1, MAX_IMAGE_SIDE_PX)?;
        count("height", height, 1, MAX_IMAGE_SIDE_PX)?;
        let (sx, sy) = (f64::from(width) / self.width, f64::from(height) / self.height);
        // One pixel of rounding at either side: 960×720 from 640×480, 1280×720 is not.
        let tolerance = 1.0 / self.width.min(self.height).max(1.0);
        Range::closed(1.0 - tolerance, 1.0 + tolerance)
            .check("width/height scale ratio (the same aspect ratio)", sx / sy)?;
        Ok(Self {
            width: f64::from(width),
            height: f64::from(height),
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            r_bc: self.r_bc,
        })
    }

    /// Camera→world rotation `R_WC = R_WB · R_BC` for a body attitude `R_WB` (from VIO).
    pub fn r_wc(&self, attitude_wb: &UnitQuaternion<f64>) -> Rotation3<f64> {
        attitude_wb.to_rotation_matrix() * self.r_bc
    }

    /// Normalised image coordinates (x̄, ȳ) of a pixel, eq. camera_model_pinhole_2.
    pub fn normalise(&self, x_px: f64, y_px: f64) -> (f64, f64) {
        ((x_px - self.cx) / self.fx, (y_px - self.cy) / self.fy)
    }

    /// Projects a point given in camera coordinates to pixels; `None` behind the camera.
    pub fn project(&self, p_c: &Vector3<f64>) -> Option<(f64, f64)> {
        (p_c.z > 0.0)
            .then(|| (self.cx + self.fx * p_c.x / p_c.z, self.cy + self.fy * p_c.y / p_c.z))
    }

    /// Whether a pixel lies inside the image (borders included).
    pub fn contains(&self, x_px: f64, y_px: f64) -> bool {
        (0.0..=self.width).contains(&x_px) && (0.0..=self.height).contains(&y_px)
    }
}

/// The factors that take a box from an `image`'s pixels (0 × 0: already the calibration's)
/// into the `calibration`'s; `None` when the two differ in aspect ratio by more than a pixel.
pub fn to_calibration(image: (u32, u32), calibration: (u32, u32)) -> Option<[f64; 2]> {
    if image.0 == 0 || image.1 == 0 || image == calibration {
        return Some([1.0, 1.0]);
    }
    let sx = f64::from(calibration.0) / f64::from(image.0);
    let sy = f64::from(calibration.1) / f64::from(image.1);
    let tolerance = 1.0 / f64::from(calibration.0.min(calibration.1).max(1));
    ((sx / sy - 1.0).abs() <= tolerance).then_some([sx, sy])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rescaled_camera_sees_a_point_at_the_same_place_of_the_picture() {
        let cam = PinholeCamera::reference();
        let big = cam.scaled(960, 720).expect("4:3 to 4:3");
        assert_eq!((big.width, big.height), (960.0, 720.0));
        assert!(
            (big.fx - 616.6350942 * 1.5).abs() < 1e-9 && (big.cy - 238.21955117 * 1.5).abs() < 1e-9
        );
        let p = Vector3::new(0.3, -0.2, 2.5);
        let (u, v) = cam.project(&p).expect("in front");
        let (bu, bv) = big.project(&p).expect("in front");
        assert!((bu - 1.5 * u).abs() < 1e-9 && (bv - 1.5 * v).abs() < 1e-9);
        // The same normalised ray either way: the estimator's geometry does not change.
        let (a, b) = (cam.normalise(u, v), big.normalise(bu, bv));
        assert!((a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
        // 16:9 is a crop, not a rescale; zero is no image.
        let err = cam.scaled(1280, 720).expect_err("another aspect ratio").to_string();
        assert!(err.contains("aspect ratio"), "{err}");
        assert!(cam.scaled(0, 480).is_err());
    }

    #[test]
    fn optical_axis_points_forward_and_down_by_eleven_degrees() {
        let cam = PinholeCamera::reference();
        let axis_b = cam.r_bc * Vector3::z();
        let down = (-axis_b.z).asin().to_degrees();
        assert!((down - 11.0).abs() < 1e-12, "pitch {down}");
        assert!(axis_b.x > 0.98 && axis_b.y.abs() < 1e-15);
        // Image right is body right (−y), image down has a downward component.
        assert!(((cam.r_bc * Vector3::x()) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-15);
        assert!((cam.r_bc * Vector3::y()).z < -0.98);
    }

    #[test]
    fn bad_intrinsics_are_rejected() {
        let mut cfg = CameraConfig { fx: 0.0, ..CameraConfig::default() };
        assert!(PinholeCamera::new(&cfg).is_err());
        cfg.fx = f64::NAN;
        assert!(PinholeCamera::new(&cfg).is_err());
        cfg = CameraConfig { width: 0, ..CameraConfig::default() };
        assert!(PinholeCamera::new(&cfg).is_err());
    }

    #[test]
    fn project_then_normalise_round_trips() {
        let cam = PinholeCamera::reference();
        let p = Vector3::new(0.3, -0.2, 2.5);
        let (u, v) = cam.project(&p).unwrap();
        let (xb, yb) = cam.normalise(u, v);
        assert!((xb - 0.3 / 2.5).abs() < 1e-12 && (yb + 0.2 / 2.5).abs() < 1e-12);
        assert!(cam.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }
}
