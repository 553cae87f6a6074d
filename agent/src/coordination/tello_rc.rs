//! The last step to the Tello SDK command `rc a b c d` (a = roll/left-right, b = pitch/forward-back,
//! c = throttle/up-down, d = yaw; each an integer percent in −100..100).
//!
//! This is the only place where degrees and percent appear. Both control paths end here:
//! - the paper path: u (eq. ctrl_pr) → [`super::tilt_from_acceleration`] (eq. ol_sys__) →
//!   optional [`super::TiltSaturation`] → [`TelloRcConfig::from_tilt`];
//! - the reference-code path (TelloSwarm): [`reference_rc`], which writes the same law with yaw
//!   ψ = 0 directly in terms of the consensus term U_i, then calls [`TelloRcConfig::from_tilt`].
//!
//! Rounding is half-to-even (Python's `round`, which the reference uses), then clamping to ±100.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::CoordinationError;
use super::consensus::ConsensusGains;
use super::tilt::{GRAVITY, Tilt};
use crate::range::Range;

/// One Tello `rc` command, in SDK order and units (percent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RcCommand {
    /// a: roll, > 0 = right.
    pub roll: i8,
    /// b: pitch, > 0 = forward.
    pub pitch: i8,
    /// c: throttle (vertical speed), > 0 = up.
    pub throttle: i8,
    /// d: yaw rate, > 0 = clockwise seen from above (the SDK's sense).
    pub yaw: i8,
}

impl RcCommand {
    /// The SDK text `rc a b c d` (no I/O here; the driver sends it).
    pub fn to_sdk(&self) -> String {
        format!("rc {} {} {} {}", self.roll, self.pitch, self.throttle, self.yaw)
    }
}

/// What happened to the channels of one command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RcFlags {
    /// At least one channel's input was NaN or infinite and was replaced by 0 (hover on that axis).
    pub non_finite: bool,
    /// At least one channel was clamped to ±100.
    pub saturated: bool,
}

impl RcFlags {
    fn merge(self, other: Self) -> Self {
        Self {
            non_finite: self.non_finite || other.non_finite,
            saturated: self.saturated || other.saturated,
        }
    }
}

/// A command and its flags.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RcOutput {
    /// The command to send.
    pub command: RcCommand,
    /// Whether any channel was non-finite or saturated.
    pub flags: RcFlags,
}

/// The shared final step: round half-to-even (`f64::round_ties_even`, like Python's `round` in the
/// reference code), then clamp to [−100, 100]. Non-finite → 0 with `non_finite` set.
pub fn to_rc_percent(value: f64) -> (i8, RcFlags) {
    if !value.is_finite() {
        return (0, RcFlags { non_finite: true, saturated: false });
    }
    // Round first, then clamp: the reference does it in this order, and it matters only in that
    // 100.4 → 100 is not reported as saturated.
    let r = value.round_ties_even();
    let saturated = r.abs() > 100.0;
    // The clamp makes the cast exact (|r| ≤ 100 is an integer-valued f64).
    (r.clamp(-100.0, 100.0) as i8, RcFlags { non_finite: false, saturated })
}

/// Scale factors from SI to Tello rc percent.
///
/// `Default`: 10 % per degree of tilt (the reference code's `·(180/π)·10`, so ±100 % ↔ ±10°);
/// 1.0 m/s and 100 °/s at full stick for throttle and yaw. The last two are not in the paper or
/// the reference code (which feeds its altitude PID output in percent directly and sends yaw 0):
/// they are assumptions to calibrate on the real drone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TelloRcConfig {
    /// rc percent per degree of pitch or roll.
    pub percent_per_degree: f64,
    /// Vertical speed (m/s) that maps to throttle 100 %.
    pub vertical_speed_full_scale_m_s: f64,
    /// Yaw rate (°/s) that maps to yaw 100 %.
    pub yaw_rate_full_scale_deg_s: f64,
}

impl Default for TelloRcConfig {
    fn default() -> Self {
        Self {
            percent_per_degree: 10.0,
            vertical_speed_full_scale_m_s: 1.0,
            yaw_rate_full_scale_deg_s: 100.0,
        }
    }
}

impl TelloRcConfig {
    /// Every scale factor positive: percent per degree in (0, 1000], the full-scale vertical
    /// speed in (0, 100] m/s and yaw rate in (0, 36000] °/s (a zero one would divide by zero).
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming the field (`rc.percent_per_degree`, …).
    pub fn validate(&self) -> Result<(), CoordinationError> {
        Range::left_open(0.0, 1000.0)
            .unit("%/degree")
            .check("rc.percent_per_degree", self.percent_per_degree)?;
        Range::left_open(0.0, 100.0)
            .unit("m/s")
            .check("rc.vertical_speed_full_scale_m_s", self.vertical_speed_full_scale_m_s)?;
        Range::left_open(0.0, 36_000.0)
            .unit("degrees/s")
            .check("rc.yaw_rate_full_scale_deg_s", self.yaw_rate_full_scale_deg_s)?;
        Ok(())
    }

    /// General mapping: tilt [Δθ, Δφ] in rad (eq. ol_sys__), vertical speed in m/s (> 0 up) and yaw
    /// rate in rad/s (> 0 clockwise from above, the SDK's sense) to rc percent:
    /// roll = Δφ[°]·k, pitch = Δθ[°]·k, throttle = 100·v_z/v_full, yaw = 100·ψ̇[°/s]/ψ̇_full,
    /// each through [`to_rc_percent`].
    ///
    /// A non-finite input, or a non-finite or zero scale factor (config error), gives 0 on that
    /// channel with `non_finite` set, so a bad config cannot produce a command.
    pub fn from_tilt(&self, tilt: &Tilt, vertical_speed_m_s: f64, yaw_rate_rad_s: f64) -> RcOutput {
        let (roll, f_roll) = to_rc_percent(tilt.roll.to_degrees() * self.percent_per_degree);
        let (pitch, f_pitch) = to_rc_percent(tilt.pitch.to_degrees() * self.percent_per_degree);
        // Division by a zero full scale gives ±inf or NaN, which to_rc_percent turns into 0 + flag.
        let (throttle, f_thr) =
            to_rc_percent(100.0 * vertical_speed_m_s / self.vertical_speed_full_scale_m_s);
        let (yaw, f_yaw) =
            to_rc_percent(100.0 * yaw_rate_rad_s.to_degrees() / self.yaw_rate_full_scale_deg_s);
        RcOutput {
            command: RcCommand { roll, pitch, throttle, yaw },
            flags: f_roll.merge(f_pitch).merge(f_thr).merge(f_yaw),
        }
    }
}

/// The reference code's (TelloSwarm) mapping of eq. ctrl_pr to rc percent, yaw fixed at ψ = 0:
///
/// ux = (1/g)(−α U_x − γ ṽ_x)·(180/π)·10,  uy = (1/g)(−α U_y − γ ṽ_y + v̇_ref,y)·(180/π)·10,
/// rc roll = −uy, rc pitch = ux, throttle from the altitude loop, yaw 0.
///
/// This is eq. ol_sys__ with ψ = 0 (Δθ = u_x/g, Δφ = −u_y/g, see [`super::tilt`]) except that the
/// reference drops the x component of v̇_ref (zero for the paper's profile anyway) and applies no
/// tilt saturation other than the ±100 clamp. It is computed as a [`Tilt`] and finished by
/// [`TelloRcConfig::from_tilt`] so both paths share rounding and clamping.
///
/// `consensus` is U_i from [`super::consensus::ConsensusTerm`], `velocity_error` ṽ_i, `v_ref_rate_y`
/// the y component of v̇_ref (m/s²), `vertical_speed_m_s` the altitude loop's output. Non-finite
/// inputs give 0 on the affected channels with the flag set; gains are used as given.
pub fn reference_rc(
    config: &TelloRcConfig,
    gains: &ConsensusGains,
    consensus: &Vector2<f64>,
    velocity_error: &Vector2<f64>,
    v_ref_rate_y: f64,
    vertical_speed_m_s: f64,
) -> RcOutput {
    let ax = -gains.alpha * consensus.x - gains.gamma * velocity_error.x;
    let ay = -gains.alpha * consensus.y - gains.gamma * velocity_error.y + v_ref_rate_y;
    // ux = g Δθ and uy = −g Δφ (ψ = 0); rc roll = −uy is then +Δφ in the from_tilt convention.
    let tilt = Tilt::new(ax / GRAVITY, -ay / GRAVITY);
    config.from_tilt(&tilt, vertical_speed_m_s, 0.0)
}
