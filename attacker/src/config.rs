//! The `[attack]` section of an experiment TOML.
//!
//! Every model is an optional sub-table: omitting it turns the model off, and the default
//! [`AttackConfig`] (no sub-table at all) is a pass-through. Unknown fields are errors.
//! [`AttackConfig::validate`] checks the values against the run length K and names the first
//! bad field (`attack.spurious.q`, ...).
//!
//! The detection-level models (`misclassification`, `spurious`, `bias`, `latency`) tamper with
//! the boxes of `<robot>/detections`; the image-level ones (`[attack.image.*]`, see
//! [`ImageConfig`]) tamper with the pixels of `<robot>/camera`, so that the agent's own learned
//! detector misses or hallucinates.

use serde::{Deserialize, Serialize};

use crate::AttackError;

/// Largest number of spurious boxes per frame accepted (`attack.spurious.b`).
pub const MAX_SPURIOUS: u32 = 1_000_000;

/// Largest number of trials accepted in one Bin(n, p) schedule (the trials are drawn up front).
pub const MAX_TRIALS: u64 = 100_000_000;

/// Largest number of pasted copies per frame accepted (`attack.image.paste.b`): every copy is
/// a resized patch written into the frame, so thousands would only measure the attacker's speed.
pub const MAX_PASTED: u32 = 10_000;

/// Longest message delay accepted, s (`attack.latency.delay.*`): a day. It bounds the mean of
/// the exponential model too, whose draws (at most about 37 means) then stay far inside what a
/// `std::time::Duration` holds.
pub const MAX_DELAY_S: f64 = 86_400.0;

/// Default `attack.image.occlusion.grey`: mid-grey. Not YOLO's letterbox grey (114), so that a
/// patch does not look like padding to the detector.
pub const DEFAULT_OCCLUSION_GREY: u8 = 128;

/// Default `attack.target_class`: 81, the jackal-UGV landmark.
pub const DEFAULT_TARGET_CLASS: u16 = 81;

/// `[attack]`: which robots are attacked, on which class, and by which models.
///
/// Order of the models within one tick (see [`crate::Tamper::apply`]): bias on the nominal
/// target box, then spurious boxes generated from the (biased) nominal box, then
/// misclassification on every target-class box, spurious ones included, then latency / loss
/// on the whole message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AttackConfig {
    /// Robots whose perception is attacked (robot names, e.g. `["r2"]`); the attacker node
    /// starts one [`crate::Tamper`] per target. Empty (default) = nobody.
    pub targets: Vec<String>,
    /// Class every model acts on (default 81, jackal-UGV).
    pub target_class: u16,
    /// Global window; outside it every model is off (pass-through). Absent (default) = the
    /// whole run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
    /// Misclassification β_k ~ Bin(n, p). Absent (default) = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub misclassification: Option<MisclassificationConfig>,
    /// Spurious boxes (mislocalization) b, q. Absent (default) = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spurious: Option<SpuriousConfig>,
    /// Additive bias on the nominal target box. Absent (default) = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias: Option<BiasConfig>,
    /// Message delay and loss. Absent (default) = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencyConfig>,
    /// Image-level models on the targets' camera frames (`[attack.image.*]`). Absent
    /// (default) = the camera frames are not attacked (the attacker does not subscribe to them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageConfig>,
    /// A compromised robot publishing a false state on its own key (`[attack.compromised]`,
    /// [`crate::compromise`]): its agent lies, no attacker process is needed. Absent = off.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compromised: Option<crate::CompromisedConfig>,
}

impl Default for AttackConfig {
    fn default() -> Self {
        Self {
            targets: Vec::new(),
            target_class: DEFAULT_TARGET_CLASS,
            window: None,
            misclassification: None,
            spurious: None,
            bias: None,
            latency: None,
            image: None,
            compromised: None,
        }
    }
}

/// A tick window `[start_tick, end_tick)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// First tick of the window (inclusive; default 0).
    #[serde(default)]
    pub start_tick: u64,
    /// First tick after the window (exclusive); absent (default) = until the run's end.
    /// Must be greater than `start_tick`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_tick: Option<u64>,
}

impl Window {
    /// Whether `tick` lies in the window.
    pub fn contains(&self, tick: u64) -> bool {
        tick >= self.start_tick && self.end_tick.is_none_or(|e| tick < e)
    }
}

/// `[attack.misclassification]`: β_k ~ Bin(n, p); while active, every target-class box is
/// relabelled (or removed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MisclassificationConfig {
    /// Number of Bernoulli trials over the run, each held for K/n consecutive ticks;
    /// 1 ≤ n ≤ K. Absent = K (a fresh trial every tick).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<u64>,
    /// Probability that a trial is active, in [0, 1] (required).
    pub p: f64,
    /// Class the target-class boxes are relabelled to while active (4 = airplane, as in the
    /// paper). Absent = the target-class boxes are removed instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relabel_to: Option<u16>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// `[attack.spurious]`: b boxes derived from the nominal target box while active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpuriousConfig {
    /// Number of spurious boxes per active frame, 0 ≤ b ≤ 1 000 000 (required; thousands =
    /// overload).
    pub b: u32,
    /// Relative corner noise: each corner coordinate c gets U(−q·s, q·s), q ≥ 0 and finite
    /// (0.75 = 75 %; required), with s as [`noise_scale`](Self::noise_scale) says.
    pub q: f64,
    /// What q is relative to: `"coordinate"` (s = c itself, the paper's formula as printed,
    /// the default) or `"box_size"` (s = the box's width for x corners, its height for y).
    #[serde(default)]
    pub noise_scale: NoiseScale,
    /// Optional Bin(n_s, p_s) on/off schedule; absent = always on (the paper's reference
    /// code used n_s = 400, p_s = 0.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// What the spurious boxes' corner noise q is relative to. The paper writes
/// c + U(−q c, q c) for each corner coordinate c in pixels, which makes the noise grow with the
/// box's distance from the image's top-left corner; relative to the box size is the other
/// reading (`advswarm reproduce --variant spurious_box_size` measures both).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseScale {
    /// U(−q c, q c): the paper's formula as printed.
    #[default]
    Coordinate,
    /// U(−q w, q w) on x1, x2 and U(−q h, q h) on y1, y2.
    BoxSize,
}

/// A Bin(n, p) schedule: n Bernoulli(p) trials spread over the K ticks of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Number of trials, 1 ≤ n ≤ K (required).
    pub n: u64,
    /// Probability that a trial is active, in [0, 1] (required).
    pub p: f64,
}

/// `[attack.bias]`: an additive offset on the nominal target box (the paper's
/// mislocalization, eq. unc_localization).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasConfig {
    /// Offset `[dxc, dyc, dw, dh]` in pixels added to the first target-class box of the
    /// frame; finite (required).
    pub dxywh: [f64; 4],
    /// Optional Bin(n, p) on/off schedule; absent = always on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// `[attack.latency]`: a delay per message and message loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatencyConfig {
    /// Delay model; absent (default) = no delay.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<DelayModel>,
    /// Probability that a message is lost (not published), in [0, 1] (default 0).
    #[serde(default)]
    pub drop_p: f64,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// How the per-message delay is drawn (`{ kind = "fixed", s = 0.05 }`, ...). Every value is
/// in seconds, in [0, 86400] (a day).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum DelayModel {
    /// The same delay `s` for every message.
    Fixed {
        /// Delay, s.
        s: f64,
    },
    /// Uniform on `[min_s, max_s]` (min_s ≤ max_s).
    Uniform {
        /// Lower bound, s.
        min_s: f64,
        /// Upper bound, s.
        max_s: f64,
    },
    /// Exponential with mean `mean_s` (drawn by inverse CDF: always finite).
    Exponential {
        /// Mean, s.
        mean_s: f64,
    },
}

/// `[attack.image]`: attacks on the pixels of the targets' camera frames
/// (`advswarm/<swarm>/<robot>/camera`, republished on `camera_attacked`).
///
/// Each model is an optional sub-table with its own optional Bin(n, p) `schedule` (absent =
/// always on) and `window` (combined with the global `attack.window`). Within one tick they
/// act in this order (see [`crate::image::ImageTamper`]): perturbation (it was computed against
/// the clean frame), paste (copies of the target as the frame then is), occlusion of the true
/// target box, noise over the whole frame. Where the target is needed (occlusion, paste) it is
/// the first box of `attack.target_class` among the frame's `oracle_boxes`: the attacker is
/// white-box about where the landmark is.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageConfig {
    /// Bounded pixel noise. Absent (default) = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseConfig>,
    /// A patch over part of the target's box. Absent (default) = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occlusion: Option<OcclusionConfig>,
    /// Pasted, resized copies of the target. Absent (default) = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paste: Option<PasteConfig>,
    /// An offline (FGSM/PGD) perturbation replayed from a PNG file. Absent (default) = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub perturbation: Option<PerturbationConfig>,
}

impl ImageConfig {
    /// Whether at least one image model is configured.
    pub fn has_models(&self) -> bool {
        self.noise.is_some()
            || self.occlusion.is_some()
            || self.paste.is_some()
            || self.perturbation.is_some()
    }
}

/// How `[attack.image.noise]` draws its per-channel offsets.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// An integer uniform on [−⌊eps⌋, ⌊eps⌋] per channel per pixel (default).
    #[default]
    Uniform,
    /// ±⌊eps⌋ with equal odds per channel per pixel (the corner of the L∞ ball, as FGSM's sign
    /// step; the largest L2 for the budget).
    Sign,
}

/// `[attack.image.noise]`: bounded noise on every pixel, clamped to [0, 255]; the change of
/// any channel is at most `eps` (L∞ budget, 0–255 units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// L∞ budget in 0–255 units, finite, in [0, 255] (required). Offsets are integers, so the
    /// budget used is ⌊eps⌋ (eps < 1 changes nothing).
    pub eps: f64,
    /// `"uniform"` (default) or `"sign"`, see [`NoiseKind`].
    #[serde(default)]
    pub kind: NoiseKind,
    /// Optional Bin(n, p) on/off schedule; absent = always on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// What `[attack.image.occlusion]` paints its patch with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OcclusionFill {
    /// Solid grey of level `grey` on all three channels (default).
    #[default]
    Grey,
    /// Uniform random bytes, 0–255 per channel per pixel (seeded per tick).
    Noise,
}

/// `[attack.image.occlusion]`: a rectangle of the target box's aspect ratio covering `fraction`
/// of the box's pixels, at a seeded uniform position inside the box. A frame without a target
/// box (or with a non-finite one, or one outside the image) is left alone, and that is counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OcclusionConfig {
    /// Fraction of the box's area to cover, in (0, 1] (required); the patch's pixel count is
    /// the nearest a whole-pixel rectangle gets to it (the log has the fraction achieved).
    pub fraction: f64,
    /// Growth of the target box before the patch is placed, as a fraction of its width and
    /// height on each side, in [0, 2] (default 0). The oracle box is the landmark's nominal
    /// frontal box; a body seen from above and from its near face shows a little more (its top,
    /// its nearer front), which a detector still finds: 0.25 covers that.
    #[serde(default)]
    pub margin: f64,
    /// `"grey"` (default) or `"noise"`, see [`OcclusionFill`].
    #[serde(default)]
    pub fill: OcclusionFill,
    /// Grey level of `fill = "grey"`, 0–255 (default 128).
    #[serde(default = "default_grey")]
    pub grey: u8,
    /// Optional Bin(n, p) on/off schedule; absent = always on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

fn default_grey() -> u8 {
    DEFAULT_OCCLUSION_GREY
}

/// `[attack.image.paste]`: b copies of the target's box region, resized (bilinear) into boxes
/// derived as `[attack.spurious]` derives its boxes: each corner c of (x1, y1, x2, y2) becomes
/// clamp(c + U(−q·c, q·c), 0, W or H). The detector itself then produces the spurious boxes;
/// same b and q as `attack.spurious` for a like-for-like comparison. Degenerate boxes (x2 ≤ x1,
/// y2 ≤ y1, or less than one pixel) are skipped and counted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PasteConfig {
    /// Number of copies per active frame, 0 ≤ b ≤ 10 000 (required).
    pub b: u32,
    /// Relative corner noise, q ≥ 0 and finite (0.75 = 75 %; required).
    pub q: f64,
    /// Optional Bin(n, p) on/off schedule; absent = always on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// `[attack.image.perturbation]`: replays a perturbation δ computed offline (FGSM/PGD against
/// the shipped detector) by adding it to every frame, clamped to [0, 255].
///
/// The file is a PNG of the frames' size, 8 bits per channel, RGB (RGBA: alpha ignored; grey:
/// the same δ on all three channels), each channel storing 128 + δ, so δ ∈ [−128, 127] in
/// 0–255 units. It is read when the attacker starts (missing or unreadable = an error naming
/// it); a frame of another size is an error naming it too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationConfig {
    /// Path of the PNG (required); a relative path is relative to the working directory.
    pub file: String,
    /// Optional L∞ clamp on δ, in [0, 255]: δ is clipped to [−eps, eps] before it is added.
    /// Absent = δ as stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    /// Optional Bin(n, p) on/off schedule; absent = always on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

fn bad(field: &str, reason: impl Into<String>) -> AttackError {
    AttackError::Invalid { field: field.to_string(), reason: reason.into() }
}

fn check_p(field: &str, p: f64) -> Result<(), AttackError> {
    if !(0.0..=1.0).contains(&p) {
        return Err(bad(field, format!("{p} is not a probability in [0, 1]")));
    }
    Ok(())
}

/// A relative corner noise: finite and ≥ 0. No upper bound: every derived corner is clipped to
/// the frame, so even q = 1e300 gives boxes (tests/degenerate.rs flies it).
fn check_q(field: &str, q: f64) -> Result<(), AttackError> {
    if !q.is_finite() || q < 0.0 {
        return Err(bad(field, format!("{q} is not a finite, non-negative number")));
    }
    Ok(())
}

/// A delay in seconds: finite and in [0, [`MAX_DELAY_S`]].
fn check_delay(field: &str, s: f64) -> Result<(), AttackError> {
    if !(s.is_finite() && (0.0..=MAX_DELAY_S).contains(&s)) {
        return Err(bad(field, format!("{s:?} is not a delay in [0, {MAX_DELAY_S}] s")));
    }
    Ok(())
}

pub(crate) fn check_n(field: &str, n: u64, ticks: u64) -> Result<(), AttackError> {
    if n == 0 {
        return Err(bad(field, "must be at least 1"));
    }
    if n > ticks {
        return Err(bad(field, format!("{n} trials exceed the run's K = {ticks} ticks")));
    }
    if n > MAX_TRIALS {
        return Err(bad(field, format!("{n} trials exceed the maximum {MAX_TRIALS}")));
    }
    Ok(())
}

fn check_window(prefix: &str, w: &Option<Window>) -> Result<(), AttackError> {
    if let Some(w) = w
        && let Some(end) = w.end_tick
        && end <= w.start_tick
    {
        return Err(bad(
            &format!("{prefix}.window.end_tick"),
            format!("{end} is not after start_tick {}", w.start_tick),
        ));
    }
    Ok(())
}

fn check_schedule(prefix: &str, s: &ScheduleConfig, ticks: u64) -> Result<(), AttackError> {
    check_n(&format!("{prefix}.n"), s.n, ticks)?;
    check_p(&format!("{prefix}.p"), s.p)
}

/// A pixel budget in 0–255 units: finite and in [0, 255].
fn check_level(field: &str, v: f64) -> Result<(), AttackError> {
    if !v.is_finite() || !(0.0..=255.0).contains(&v) {
        return Err(bad(field, format!("{v} is not a level in [0, 255]")));
    }
    Ok(())
}

fn check_model(
    prefix: &str,
    schedule: &Option<ScheduleConfig>,
    window: &Option<Window>,
    ticks: u64,
) -> Result<(), AttackError> {
    if let Some(sc) = schedule {
        check_schedule(&format!("{prefix}.schedule"), sc, ticks)?;
    }
    check_window(prefix, window)
}

impl ImageConfig {
    /// Checks every value for a run of `ticks` ticks; the error names the first bad field
    /// (`attack.image.noise.eps`, ...). Does not open the perturbation file: that is done
    /// when the attack is built ([`crate::image::ImageTamper::new`]).
    pub fn validate(&self, ticks: u64) -> Result<(), AttackError> {
        if let Some(n) = &self.noise {
            check_level("attack.image.noise.eps", n.eps)?;
            check_model("attack.image.noise", &n.schedule, &n.window, ticks)?;
        }
        if let Some(o) = &self.occlusion {
            if !(o.fraction > 0.0 && o.fraction <= 1.0) {
                return Err(bad(
                    "attack.image.occlusion.fraction",
                    format!("{} is not a fraction in (0, 1]", o.fraction),
                ));
            }
            if !(o.margin.is_finite() && (0.0..=2.0).contains(&o.margin)) {
                return Err(bad(
                    "attack.image.occlusion.margin",
                    format!("{} is not a margin in [0, 2]", o.margin),
                ));
            }
            check_model("attack.image.occlusion", &o.schedule, &o.window, ticks)?;
        }
        if let Some(p) = &self.paste {
            if p.b > MAX_PASTED {
                return Err(bad(
                    "attack.image.paste.b",
                    format!("{} exceeds the maximum {MAX_PASTED}", p.b),
                ));
            }
            check_q("attack.image.paste.q", p.q)?;
            check_model("attack.image.paste", &p.schedule, &p.window, ticks)?;
        }
        if let Some(p) = &self.perturbation {
            if p.file.trim().is_empty() {
                return Err(bad("attack.image.perturbation.file", "is empty"));
            }
            if let Some(eps) = p.eps {
                check_level("attack.image.perturbation.eps", eps)?;
            }
            check_model("attack.image.perturbation", &p.schedule, &p.window, ticks)?;
        }
        Ok(())
    }
}

impl AttackConfig {
    /// Whether no detection-level model is configured (the attacker republishes the boxes
    /// untouched); image models do not count here, see [`Self::has_image_models`].
    pub fn is_passthrough(&self) -> bool {
        self.misclassification.is_none()
            && self.spurious.is_none()
            && self.bias.is_none()
            && self.latency.is_none()
    }

    /// Whether at least one `[attack.image.*]` model is configured: the attacker then also
    /// subscribes to the targets' camera frames and their agents read `camera_attacked`.
    pub fn has_image_models(&self) -> bool {
        self.image.as_ref().is_some_and(ImageConfig::has_models)
    }

    /// Checks every value for a run of `ticks` ticks; the error names the first bad field.
    pub fn validate(&self, ticks: u64) -> Result<(), AttackError> {
        check_window("attack", &self.window)?;
        if let Some(c) = &self.compromised {
            c.validate()?;
        }
        if let Some(image) = &self.image {
            image.validate(ticks)?;
        }
        if let Some(m) = &self.misclassification {
            check_n("attack.misclassification.n", m.n.unwrap_or(ticks), ticks)?;
            check_p("attack.misclassification.p", m.p)?;
            check_window("attack.misclassification", &m.window)?;
        }
        if let Some(s) = &self.spurious {
            if s.b > MAX_SPURIOUS {
                return Err(bad(
                    "attack.spurious.b",
                    format!("{} exceeds the maximum {MAX_SPURIOUS}", s.b),
                ));
            }
            check_q("attack.spurious.q", s.q)?;
            if let Some(sc) = &s.schedule {
                check_schedule("attack.spurious.schedule", sc, ticks)?;
            }
            check_window("attack.spurious", &s.window)?;
        }
        if let Some(b) = &self.bias {
            if let Some(v) = b.dxywh.iter().find(|v| !v.is_finite()) {
                return Err(bad("attack.bias.dxywh", format!("{v} is not finite")));
            }
            if let Some(sc) = &b.schedule {
                check_schedule("attack.bias.schedule", sc, ticks)?;
            }
            check_window("attack.bias", &b.window)?;
        }
        if let Some(l) = &self.latency {
            match l.delay {
                None => {}
                Some(DelayModel::Fixed { s }) => check_delay("attack.latency.delay.s", s)?,
                Some(DelayModel::Uniform { min_s, max_s }) => {
                    check_delay("attack.latency.delay.min_s", min_s)?;
                    check_delay("attack.latency.delay.max_s", max_s)?;
                    if max_s < min_s {
                        return Err(bad(
                            "attack.latency.delay.max_s",
                            format!("{max_s} is below min_s {min_s}"),
                        ));
                    }
                }
                Some(DelayModel::Exponential { mean_s }) => {
                    check_delay("attack.latency.delay.mean_s", mean_s)?
                }
            }
            check_p("attack.latency.drop_p", l.drop_p)?;
            check_window("attack.latency", &l.window)?;
        }
        Ok(())
    }
}
