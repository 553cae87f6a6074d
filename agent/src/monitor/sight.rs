//! Checking a neighbour by sight: does a drone box in robot i's frame sit where neighbour j
//! says it is?
//!
//! A neighbour's state message is its claim p̂_j − p_r relative to the shared landmark; robot i
//! has its own p̂_i − p_r, so the claim puts j at c_j = p̂_j − p̂_i from i (world frame). A drone
//! box is localized like the landmark (eq. rel_localization): depth z_C = f_x W/w along the
//! optical axis, the centre back-projected through the pinhole (eq. camera_model_pinhole_2) and
//! rotated into the world by R_WC — but with the opposite sign, since the box is the other
//! robot seen from this one: d = p_j − p_i = R_WC z_C [x̄, ȳ, 1]ᵀ. The two are compared with
//! S = 2σ² I₃ + R_sight (σ the estimates' stated accuracy, `estimate_sigma`) or, with
//! `estimate_sigma = 0`, S = P_i,pos + P_j,pos + R_sight; R_sight = ((ε z_C)² + σ_floor²) I₃
//! (ε a relative depth error): d² = (d − c_j)ᵀ S⁻¹ (d − c_j), χ²₃ for an honest neighbour.
//!
//! Each drone box is associated with the claim of smallest d² among those it could be (in view,
//! or inside the gate); per claim, the outcome is
//! - [`SightOutcome::Match`]: its best associated box is inside the χ²₃ gate at `gate_false_alarm`;
//! - [`SightOutcome::Mismatch`]: its best associated box is beyond the gate, or none was
//!   associated, the claim should be in view, and every box is beyond the gate from it;
//! - [`SightOutcome::Absent`]: the claim should be in view (in front, nearer than `max_range`,
//!   the drone's whole projected box inside the image) and no drone box is seen at all;
//! - [`SightOutcome::Ambiguous`]: in view, no box associated, but a box nearer another claim is
//!   inside the gate from this one too, or no distance could be computed, or the box compared
//!   is cut by the image's border or overlaps another drone box (its width is not the drone's,
//!   so neither is its depth): no evidence;
//! - [`SightOutcome::OutOfView`]: no box associated and not in view.
//!
//! Mismatch and Absent count as x = 1 and Match as x = 0 in a per-neighbour Bernoulli CUSUM
//! ([`super::neighbours`]); the other outcomes are not checks. The d² of every check against the
//! claim's own box also goes into a per-neighbour window (`window` checks, each d² counted at
//! most the gate), tested against χ²_{3N}: a lie that stays inside the one-check gate — an
//! oscillation of half a metre — moves the window's sum far sooner than the failed-check rate. With the claimed covariances,
//! P_j,pos is the neighbour's own word: a liar that also claims a huge covariance widens its
//! gate — hence the stated σ by default.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::cusum::CusumParams;
use super::nis::chi2_upper_quantile;
use super::{MonitorError, false_alarm_range};
use crate::camera::PinholeCamera;
use crate::linalg::ShiftedQuadratic;
use crate::localization::BoxObservation;
use crate::range::{Range, count};

/// The most claims checked per tick and neighbours tracked; further ones are ignored and counted.
pub const MAX_NEIGHBOURS: usize = 256;

/// The most drone boxes localized per frame (a flood of boxes costs claims × boxes distances);
/// further ones are ignored and counted.
pub const MAX_DRONE_BOXES: usize = 64;

/// `[monitor.sight]`: the neighbour check by sight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SightConfig {
    /// Whether the check runs (default true; it needs [`SightInput`] in the tick).
    pub enabled: bool,
    /// The drone's class id in the detector's class map (default 80).
    pub drone_class: u32,
    /// The drone's width W, m, in (0, 100] (default 0.175, a Tello): the depth is f_x W / w.
    pub drone_width: f64,
    /// The drone's height, m, in (0, 100] (default 0.041): with W, the box a claim should make.
    pub drone_height: f64,
    /// ε, the standard deviation of the depth as a fraction of it, in [0, 10]. Absent: by the
    /// perception source ([`super::MonitorConfig::for_perception`]) — [`DEPTH_ERROR_ORACLE`]
    /// with the oracle camera, [`DEPTH_ERROR_DETECTOR`] with the learned detector.
    pub depth_error: Option<f64>,
    /// σ_floor, m, in (0, 100], added in quadrature to ε z_C (default 0.05).
    pub floor: f64,
    /// A claim farther than this is not expected to be seen, m, in (0, 1000] (default 6).
    pub max_range: f64,
    /// σ of each robot's position estimate per axis, m, in [0, 100] (default 0.1): the check's
    /// S is 2σ² I + R_sight. 0: the covariances as claimed, P_i + P_j + R_sight. The stated σ is
    /// the default because a claimed P_j is the claimant's to choose (a liar widens its own
    /// gate), and the paper's filter (q_pos = 0.05 m² a step) claims ‖P‖ near 1 m² where its
    /// errors are a few centimetres, which would hide a 1 m lie.
    pub estimate_sigma: f64,
    /// The χ²₃ gate's false-alarm rate per check, in [1e-12, 0.5] (default 1e-3: d² ≤ 16.27).
    pub gate_false_alarm: f64,
    /// The CUSUM's nominal rate of failed checks p0 in (0, 1) (default 0.1).
    pub p0: f64,
    /// Its rate to detect p1 in (p0, 1) (default 0.5).
    pub p1: f64,
    /// Its false-alarm rate per check, in [1e-12, 0.5] (default 1e-4).
    pub false_alarm: f64,
    /// N, the checks against a claim's own box whose d² the window sums, in [0, 100000]
    /// (default 20; 0: no window test).
    pub window: usize,
    /// The window test's false-alarm rate per test, in [1e-12, 0.5] (default 1e-4: with N = 20,
    /// Σ d² > χ²₆₀ at 1 − 10⁻⁴ = 109.5).
    pub window_false_alarm: f64,
}

impl Default for SightConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            drone_class: 80,
            drone_width: 0.175,
            drone_height: 0.041,
            depth_error: None,
            floor: 0.05,
            max_range: 6.0,
            estimate_sigma: 0.1,
            gate_false_alarm: 1e-3,
            p0: 0.1,
            p1: 0.5,
            false_alarm: 1e-4,
            window: 20,
            window_false_alarm: 1e-4,
        }
    }
}

impl SightConfig {
    /// The CUSUM's parameters.
    pub fn params(&self) -> CusumParams {
        CusumParams { p0: self.p0, p1: self.p1, false_alarm: self.false_alarm }
    }

    /// Every field in its range.
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming `sight.<field>`.
    pub fn validate(&self) -> Result<(), MonitorError> {
        count("sight.drone_class", self.drone_class, 0, 65_535)?;
        let size = Range::left_open(0.0, 100.0).unit("m");
        size.check("sight.drone_width", self.drone_width)?;
        size.check("sight.drone_height", self.drone_height)?;
        if let Some(e) = self.depth_error {
            Range::closed(0.0, 10.0).check("sight.depth_error", e)?;
        }
        size.check("sight.floor", self.floor)?;
        Range::left_open(0.0, 1000.0).unit("m").check("sight.max_range", self.max_range)?;
        Range::closed(0.0, 100.0).unit("m").check("sight.estimate_sigma", self.estimate_sigma)?;
        false_alarm_range().check("sight.gate_false_alarm", self.gate_false_alarm)?;
        count("sight.window", self.window, 0, super::nis::MAX_WINDOW)?;
        false_alarm_range().check("sight.window_false_alarm", self.window_false_alarm)?;
        self.params().validate("sight")
    }

    /// The window test's threshold, χ²_{3N} at 1 − `window_false_alarm`; `None` without a window.
    ///
    /// # Errors
    /// [`MonitorError::Threshold`] when no finite quantile comes out.
    pub fn window_threshold(&self) -> Result<Option<f64>, MonitorError> {
        if self.window == 0 {
            return Ok(None);
        }
        let dof = (super::nis::DOF_PER_MEASUREMENT * self.window) as f64;
        chi2_upper_quantile(dof, self.window_false_alarm)
            .map(Some)
            .ok_or(MonitorError::Threshold { field: "sight.window_false_alarm".into() })
    }
}

/// A neighbour's claim, as robot i received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Claim {
    /// The neighbour's id (the bank's [`super::MonitorKind::Sight`] names it).
    pub neighbour: usize,
    /// Its claimed p̂_j − p_r, world frame, m.
    pub position: Vector3<f64>,
    /// Its claimed P_j,pos, m².
    pub cov: Matrix3<f64>,
}

/// What one tick's check needs, all plain numbers.
#[derive(Debug, Clone, Copy)]
pub struct SightInput<'a> {
    /// Robot i's camera.
    pub camera: &'a PinholeCamera,
    /// Its camera→world rotation at the frame.
    pub r_wc: Rotation3<f64>,
    /// The frame's detections (boxes of other classes are skipped).
    pub boxes: &'a [BoxObservation],
    /// Robot i's own p̂_i − p_r, world frame, m.
    pub own_position: Vector3<f64>,
    /// Its P_i,pos, m².
    pub own_cov: Matrix3<f64>,
    /// The neighbours' claims.
    pub claims: &'a [Claim],
}

/// A drone box localized: d = p_j − p_i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenDrone {
    /// Index of the box in the frame's detections.
    pub index: usize,
    /// d, world frame, m.
    pub offset: Vector3<f64>,
    /// z_C, m.
    pub depth: f64,
    /// Whether the box shows the whole drone: not cut by the image's border (within
    /// [`EDGE_PX`]) and not overlapping another drone box. A cut or overlapped box is narrower
    /// than the drone, so its depth f_x W / w is too far; such a box is evidence of nothing.
    pub whole: bool,
}

/// ε of the oracle camera, whose drone boxes are the drones' projections: 5 %.
pub const DEPTH_ERROR_ORACLE: f64 = 0.05;

/// ε of the learned detector: its drone boxes' widths err by 20 % and more over runs of frames
/// (measured in the staggered formation, where the back row sees the front row's drones), far
/// more than its 3 % on the landmark; 15 % keeps the window test quiet there.
pub const DEPTH_ERROR_DETECTOR: f64 = 0.15;

/// A box edge this near the image's border (px) may be the border cutting the drone.
pub const EDGE_PX: f64 = 1.5;

/// One claim's outcome (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SightOutcome {
    /// Seen where claimed.
    Match,
    /// Seen, but not where claimed; or in view and nothing near the claim.
    Mismatch,
    /// In view, and no drone box at all.
    Absent,
    /// In view, no box of its own, one of another claim's near it.
    Ambiguous,
    /// Nothing seen of it and not expected to be.
    OutOfView,
}

impl SightOutcome {
    /// The CUSUM's x: `Some(true)` against the claim, `Some(false)` for it, `None` no check.
    pub fn evidence(self) -> Option<bool> {
        match self {
            Self::Match => Some(false),
            Self::Mismatch | Self::Absent => Some(true),
            Self::Ambiguous | Self::OutOfView => None,
        }
    }
}

/// One claim checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClaimCheck {
    /// The neighbour.
    pub neighbour: usize,
    /// c_j = p̂_j − p̂_i, m.
    pub claimed: Vector3<f64>,
    /// The outcome.
    pub outcome: SightOutcome,
    /// The box it was compared with (its own best, else the nearest), if any.
    pub box_index: Option<usize>,
    /// That box's d².
    pub d2: Option<f64>,
    /// Whether that box is the claim's own (associated with it, not only the nearest): only
    /// then is its d² evidence about this claim for the window test.
    pub own_box: bool,
}

/// One tick's check of every claim.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SightCheck {
    /// The usable claims, in input order.
    pub claims: Vec<ClaimCheck>,
    /// The drone boxes localized.
    pub seen: Vec<SeenDrone>,
    /// Drone boxes, claims or own estimates ignored as non-finite, degenerate or repeated.
    pub ignored: u64,
}

/// The validated geometry of the check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SightGeometry {
    class: i64,
    width: f64,
    height: f64,
    depth_error: f64,
    floor2: f64,
    max_range: f64,
    /// 2σ² of [`SightConfig::estimate_sigma`]; 0: the claimed covariances.
    estimates_var: f64,
    gate: f64,
}

impl SightGeometry {
    /// From a validated configuration; the gate is χ²₃ at 1 − `gate_false_alarm`.
    ///
    /// # Errors
    /// As [`SightConfig::validate`], or [`MonitorError::Threshold`].
    pub fn new(cfg: &SightConfig) -> Result<Self, MonitorError> {
        cfg.validate()?;
        let gate = chi2_upper_quantile(3.0, cfg.gate_false_alarm)
            .ok_or(MonitorError::Threshold { field: "sight.gate_false_alarm".into() })?;
        Ok(Self {
            class: i64::from(cfg.drone_class),
            width: cfg.drone_width,
            height: cfg.drone_height,
            depth_error: cfg.depth_error.unwrap_or(DEPTH_ERROR_ORACLE),
            floor2: cfg.floor * cfg.floor,
            max_range: cfg.max_range,
            estimates_var: 2.0 * cfg.estimate_sigma * cfg.estimate_sigma,
            gate,
        })
    }

    /// The χ²₃ gate on d².
    pub fn gate(&self) -> f64 {
        self.gate
    }

    /// The isotropic R_sight at depth z: (ε z)² + σ_floor².
    pub fn r_sight(&self, depth: f64) -> f64 {
        let sd = self.depth_error * depth;
        sd * sd + self.floor2
    }

    /// d = R_WC z_C [x̄, ȳ, 1]ᵀ of a drone box: `None` for another class; `Some(None)` for a
    /// drone box that cannot be used (non-finite, not positive in size, centre off the image).
    pub fn localize(
        &self,
        camera: &PinholeCamera,
        r_wc: &Rotation3<f64>,
        index: usize,
        b: &BoxObservation,
    ) -> Option<Option<SeenDrone>> {
        if b.class != self.class {
            return None;
        }
        let [x, y, w, h] = b.xywh;
        let usable = b.xywh.iter().all(|v| v.is_finite()) && w > 0.0 && h > 0.0;
        if !usable || !camera.contains(x, y) {
            return Some(None);
        }
        let (xb, yb) = camera.normalise(x, y);
        let depth = camera.fx * self.width / w;
        let offset = r_wc * Vector3::new(xb, yb, 1.0) * depth;
        let ok = depth.is_finite() && depth > 0.0 && offset.iter().all(|v| v.is_finite());
        let inside = x - w / 2.0 >= EDGE_PX
            && y - h / 2.0 >= EDGE_PX
            && x + w / 2.0 <= camera.width - EDGE_PX
            && y + h / 2.0 <= camera.height - EDGE_PX;
        Some(ok.then_some(SeenDrone { index, offset, depth, whole: inside }))
    }

    /// Whether a drone at offset d from this camera should be seen: in front, nearer than
    /// `max_range`, and its whole W × H box inside the image with a margin of two standard
    /// deviations of d on each side (2 √(2σ² + σ_floor²) at its depth): a claim near the
    /// image's edge may be just outside it, and its drone's absence there is no evidence.
    pub fn in_view(&self, camera: &PinholeCamera, r_wc: &Rotation3<f64>, d: &Vector3<f64>) -> bool {
        let range = d.norm();
        if range.is_nan() || range > self.max_range {
            return false;
        }
        let p_c = r_wc.inverse_transform_vector(d);
        let Some((u, v)) = camera.project(&p_c) else { return false };
        let margin = 2.0 * (self.estimates_var + self.floor2).sqrt();
        let (hw, hh) = (
            camera.fx * (self.width / 2.0 + margin) / p_c.z,
            camera.fy * (self.height / 2.0 + margin) / p_c.z,
        );
        camera.contains(u - hw, v - hh) && camera.contains(u + hw, v + hh)
    }

    /// Checks every claim against the frame's drone boxes (see the module doc).
    pub fn check(&self, input: &SightInput<'_>) -> SightCheck {
        let mut out = SightCheck::default();
        if !(input.own_position.iter().all(|v| v.is_finite()) && finite3(&input.own_cov)) {
            out.ignored += 1;
            return out;
        }
        self.see_drones(input, &mut out);
        let claims = self.usable_claims(input, &mut out);
        self.judge_claims(input, &claims, &mut out);
        out
    }

    /// Localizes the frame's drone boxes into `out.seen` (at most [`MAX_DRONE_BOXES`], the
    /// unusable ones counted as ignored), and marks those that overlap as not whole.
    fn see_drones(&self, input: &SightInput<'_>, out: &mut SightCheck) {
        for (index, b) in input.boxes.iter().enumerate() {
            match self.localize(input.camera, &input.r_wc, index, b) {
                Some(Some(seen)) if out.seen.len() < MAX_DRONE_BOXES => out.seen.push(seen),
                Some(_) => out.ignored += 1,
                None => {}
            }
        }
        // Two drone boxes that overlap: one drone hides part of the other, or the detector
        // merged or split them; neither box's width is a drone's.
        let boxes = input.boxes;
        for a in 0..out.seen.len() {
            for b in (a + 1)..out.seen.len() {
                if overlap(&boxes[out.seen[a].index].xywh, &boxes[out.seen[b].index].xywh) {
                    out.seen[a].whole = false;
                    out.seen[b].whole = false;
                }
            }
        }
    }

    /// Per usable claim: its neighbour, c_j and the decomposed 2σ² I (or P_i + P_j); a
    /// repeated, non-finite or degenerate claim, or one past [`MAX_NEIGHBOURS`], is counted
    /// as ignored in `out`.
    fn usable_claims(&self, input: &SightInput<'_>, out: &mut SightCheck) -> Vec<UsableClaim> {
        let mut claims: Vec<UsableClaim> = Vec::new();
        for c in input.claims {
            let repeated =
                claims.len() >= MAX_NEIGHBOURS || claims.iter().any(|(n, _, _)| *n == c.neighbour);
            let finite = c.position.iter().all(|v| v.is_finite()) && finite3(&c.cov);
            let b = if self.estimates_var > 0.0 {
                Matrix3::identity() * self.estimates_var
            } else {
                input.own_cov + c.cov
            };
            let quad = ShiftedQuadratic::new(&((b + b.transpose()) * 0.5));
            // S ≥ P_i + P_j + σ_floor² I must be positive definite.
            if repeated || !finite || quad.eval(&Vector3::zeros(), self.floor2).is_none() {
                out.ignored += 1;
                continue;
            }
            claims.push((c.neighbour, c.position - input.own_position, quad));
        }
        claims
    }

    /// Judges each usable claim against the drones seen in `out`, into `out.claims`.
    fn judge_claims(&self, input: &SightInput<'_>, claims: &[UsableClaim], out: &mut SightCheck) {
        // d2[j][b], None where it cannot be computed.
        let d2: Vec<Vec<Option<f64>>> = claims
            .iter()
            .map(|(_, c, quad)| {
                let each = |s: &SeenDrone| quad.eval(&(s.offset - c), self.r_sight(s.depth));
                out.seen.iter().map(each).collect()
            })
            .collect();
        let visible: Vec<bool> =
            claims.iter().map(|(_, c, _)| self.in_view(input.camera, &input.r_wc, c)).collect();
        // Each box to its nearest claim among those that could be it — in view, or inside the
        // gate — ties to the earlier claim: a box is no drone whose claim puts it out of sight,
        // and taking it for one would blame a truthful neighbour for a liar's box.
        let owner: Vec<Option<usize>> = (0..out.seen.len())
            .map(|b| {
                (0..claims.len())
                    .filter_map(|j| d2[j][b].map(|d| (j, d)))
                    .filter(|&(j, d)| visible[j] || d <= self.gate)
                    .min_by(|x, y| x.1.total_cmp(&y.1))
                    .map(|(j, _)| j)
            })
            .collect();
        for (j, (neighbour, claimed, _)) in claims.iter().enumerate() {
            let best = |own: bool| {
                (0..out.seen.len())
                    .filter(|&b| !own || owner[b] == Some(j))
                    .filter_map(|b| d2[j][b].map(|d| (b, d)))
                    .min_by(|x, y| x.1.total_cmp(&y.1))
            };
            let in_view = || visible[j];
            let own = best(true);
            let whole = |b: usize| out.seen[b].whole;
            let own_box = own.is_some_and(|(b, _)| whole(b));
            let (outcome, nearest) = match own {
                // Its own box cut or overlapped: the drone is there, its depth is not known.
                Some(own) if !whole(own.0) => (SightOutcome::Ambiguous, Some(own)),
                Some((b, d)) if d <= self.gate => (SightOutcome::Match, Some((b, d))),
                Some(own) => (SightOutcome::Mismatch, Some(own)),
                None if !in_view() => (SightOutcome::OutOfView, best(false)),
                None if out.seen.is_empty() => (SightOutcome::Absent, None),
                None => match best(false) {
                    Some((b, d)) if d > self.gate && whole(b) => {
                        (SightOutcome::Mismatch, Some((b, d)))
                    }
                    nearest => (SightOutcome::Ambiguous, nearest),
                },
            };
            let check = ClaimCheck {
                neighbour: *neighbour,
                claimed: *claimed,
                outcome,
                box_index: nearest.map(|(b, _)| out.seen[b].index),
                d2: nearest.map(|(_, d)| d),
                own_box,
            };
            out.claims.push(check);
        }
    }
}

/// A usable claim: the neighbour, c_j (its claimed position less ours), and the decomposed
/// covariance of their difference.
type UsableClaim = (usize, Vector3<f64>, ShiftedQuadratic);

/// Whether every entry of a 3 × 3 matrix is finite.
fn finite3(m: &Matrix3<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

/// Whether two boxes (centre x, centre y, width, height) share any area.
fn overlap(a: &[f64; 4], b: &[f64; 4]) -> bool {
    (a[0] - b[0]).abs() * 2.0 < a[2] + b[2] && (a[1] - b[1]).abs() * 2.0 < a[3] + b[3]
}
