//! The `[attack]` section of an experiment TOML.
//!
//! Every model is an optional sub-table: omitting it turns the model off, and the default
//! [`AttackConfig`] (no sub-table at all) is a pass-through. Unknown fields are errors.
//! [`AttackConfig::validate`] checks the values against the run length K and names the first
//! bad field (`attack.spurious.q`, ...).

use serde::{Deserialize, Serialize};

use crate::AttackError;

/// Largest number of spurious boxes per frame accepted (`attack.spurious.b`).
pub const MAX_SPURIOUS: u32 = 1_000_000;

/// Largest number of trials accepted in one Bin(n, p) schedule (the trials are drawn up front).
pub const MAX_TRIALS: u64 = 100_000_000;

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
    /// Relative corner noise: each corner coordinate c gets U(−q·c, q·c), q ≥ 0 and finite
    /// (0.75 = 75 %; required).
    pub q: f64,
    /// Optional Bin(n_s, p_s) on/off schedule; absent = always on (the paper's reference
    /// code used n_s = 400, p_s = 0.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleConfig>,
    /// Window of this model (combined with the global one); absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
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
/// in seconds, finite and non-negative.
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

fn bad(field: &str, reason: impl Into<String>) -> AttackError {
    AttackError::Invalid { field: field.to_string(), reason: reason.into() }
}

fn check_p(field: &str, p: f64) -> Result<(), AttackError> {
    if !(0.0..=1.0).contains(&p) {
        return Err(bad(field, format!("{p} is not a probability in [0, 1]")));
    }
    Ok(())
}

fn check_nonneg(field: &str, v: f64) -> Result<(), AttackError> {
    if !v.is_finite() || v < 0.0 {
        return Err(bad(field, format!("{v} is not a finite, non-negative number")));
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

impl AttackConfig {
    /// Whether no model is configured (the attacker republishes the boxes untouched).
    pub fn is_passthrough(&self) -> bool {
        self.misclassification.is_none()
            && self.spurious.is_none()
            && self.bias.is_none()
            && self.latency.is_none()
    }

    /// Checks every value for a run of `ticks` ticks; the error names the first bad field.
    pub fn validate(&self, ticks: u64) -> Result<(), AttackError> {
        check_window("attack", &self.window)?;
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
            check_nonneg("attack.spurious.q", s.q)?;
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
                Some(DelayModel::Fixed { s }) => check_nonneg("attack.latency.delay.s", s)?,
                Some(DelayModel::Uniform { min_s, max_s }) => {
                    check_nonneg("attack.latency.delay.min_s", min_s)?;
                    check_nonneg("attack.latency.delay.max_s", max_s)?;
                    if max_s < min_s {
                        return Err(bad(
                            "attack.latency.delay.max_s",
                            format!("{max_s} is below min_s {min_s}"),
                        ));
                    }
                }
                Some(DelayModel::Exponential { mean_s }) => {
                    check_nonneg("attack.latency.delay.mean_s", mean_s)?
                }
            }
            check_p("attack.latency.drop_p", l.drop_p)?;
            check_window("attack.latency", &l.window)?;
        }
        Ok(())
    }
}
