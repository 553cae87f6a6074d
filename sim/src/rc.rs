//! Tello `rc a b c d` percentages back to SI set-points: the exact inverse of the agent's
//! `advswarm_agent::coordination::TelloRcConfig::from_tilt` (before its rounding), so that a
//! command the agent computes for a tilt is flown as that tilt.
//!
//! Channel order is the SDK's: [roll, pitch, throttle, yaw]. Each channel is first clamped to
//! ±100 (the SDK's range; an `i8` can hold −128).

use advswarm_agent::coordination::{TelloRcConfig, Tilt};

/// The set-points one rc command asks for, in SI units and the world's conventions.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlightCommand {
    /// Commanded tilt [Δθ, Δφ] of eq. ol_sys__, radians (Δθ > 0 nose down, Δφ > 0 right side
    /// down), before saturation.
    pub tilt: Tilt,
    /// Commanded vertical speed, m/s, > 0 up.
    pub vertical_speed: f64,
    /// Commanded yaw rate ψ̇ in W (FLU, z up), rad/s, > 0 counter-clockwise seen from above.
    pub yaw_rate: f64,
}

impl FlightCommand {
    /// Maps `[roll, pitch, throttle, yaw]` percent through `cfg`:
    /// Δθ = pitch / k °, Δφ = roll / k ° (k = `percent_per_degree`),
    /// v_z = throttle / 100 · v_full, ψ̇ = −yaw / 100 · ψ̇_full (the SDK's positive yaw is
    /// clockwise seen from above, which decreases ψ in FLU).
    ///
    /// `cfg` must have positive, finite scale factors ([`crate::WorldConfig::validate`] checks).
    pub fn from_rc(rc: [i8; 4], cfg: &TelloRcConfig) -> Self {
        let [roll, pitch, throttle, yaw] = rc.map(|c| f64::from(c.clamp(-100, 100)));
        Self {
            tilt: Tilt::new(
                (pitch / cfg.percent_per_degree).to_radians(),
                (roll / cfg.percent_per_degree).to_radians(),
            ),
            vertical_speed: throttle / 100.0 * cfg.vertical_speed_full_scale_m_s,
            yaw_rate: -(yaw / 100.0 * cfg.yaw_rate_full_scale_deg_s).to_radians(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverts_the_agents_mapping() {
        let cfg = TelloRcConfig::default();
        let tilt = Tilt::new(3.7f64.to_radians(), -6.2f64.to_radians());
        // The agent's yaw argument is clockwise-positive; ours is FLU (counter-clockwise).
        let out = cfg.from_tilt(&tilt, 0.42, 0.5);
        let c = out.command;
        let back = FlightCommand::from_rc([c.roll, c.pitch, c.throttle, c.yaw], &cfg);
        assert_eq!((c.roll, c.pitch, c.throttle, c.yaw), (-62, 37, 42, 29));
        assert!((back.tilt.pitch - tilt.pitch).abs() < 1e-12);
        assert!((back.tilt.roll - tilt.roll).abs() < 1e-12);
        assert!((back.vertical_speed - 0.42).abs() < 1e-12);
        // 29 % of 100 °/s clockwise: −0.29·100° in FLU (the agent rounded 28.6 to 29).
        assert!((back.yaw_rate + 29f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_percent_is_clamped() {
        let cfg = TelloRcConfig::default();
        let c = FlightCommand::from_rc([-128, 127, -128, 127], &cfg);
        assert!((c.tilt.roll + 10f64.to_radians()).abs() < 1e-15);
        assert!((c.tilt.pitch - 10f64.to_radians()).abs() < 1e-15);
        assert!((c.vertical_speed + 1.0).abs() < 1e-15);
        assert!((c.yaw_rate + 100f64.to_radians()).abs() < 1e-15);
    }
}
