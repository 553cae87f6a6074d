//! The reduced-order quadrotor model of eq. ol_sys__ with the platform's inner loops, integrated
//! over one sub-step with the command and the disturbance held constant.
//!
//! State per drone: position p and velocity v in W, tilt [Δθ, Δφ] and yaw ψ.
//! - Tilt: first-order lag toward the saturated command, Δθ' = (Δθ_c − Δθ)/τ_att (solved
//!   exactly; the Tello's attitude loop is far faster than the position loop, this lag is its
//!   dominant effect). A lag from a command within ±limit never leaves ±limit.
//! - Horizontal: p'_xy = v_xy, v'_xy = g R(ψ) [Δθ, Δφ]ᵀ − c v_xy + d_xy (eq. ol_sys__, via
//!   the agent's `acceleration_from_tilt`, which owns the sign convention), integrated by RK4
//!   with the tilt and yaw evaluated exactly at the stage times.
//! - Vertical: the Tello's speed loop, v_z' = (v_z,c − v_z)/τ_z + d_z, and z' = v_z, solved
//!   exactly. The ground z = 0 clamps the height and any downward speed; the horizontal model
//!   keeps running there (no contact friction), so a landed drone should be sent zero tilt.
//! - Yaw: ψ' = ψ̇_c, exact, wrapped to [−π, π).
//!
//! d is the disturbance acceleration (wind plus white process noise), m/s².

use std::f64::consts::{PI, TAU};

use advswarm_agent::coordination::{Tilt, TiltSaturation, acceleration_from_tilt};
use nalgebra::{UnitQuaternion, Vector2, Vector3};

use crate::rc::FlightCommand;
use crate::{DynamicsConfig, WorldError};

/// The exact state of one simulated drone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneState {
    /// Robot minus landmark in W (FLU, z up), m.
    pub position: Vector3<f64>,
    /// Velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// Current pitch and roll deviations [Δθ, Δφ] of eq. ol_sys__, rad.
    pub tilt: Tilt,
    /// Yaw ψ about W's z axis, rad, in [−π, π).
    pub yaw: f64,
}

impl DroneState {
    /// A drone at rest, level, at `position` with heading `yaw` (rad).
    pub fn at_rest(position: Vector3<f64>, yaw: f64) -> Self {
        Self { position, velocity: Vector3::zeros(), tilt: Tilt::default(), yaw: wrap_angle(yaw) }
    }

    /// Body→world attitude R_WB = R_z(ψ) R_y(Δθ) R_x(Δφ). In FLU a positive rotation about the
    /// body's y (left) axis puts the nose down and one about x (forward) the right side down,
    /// matching the signs of [`Tilt`]; to first order the thrust axis R_WB e_z then tilts by
    /// R(ψ) [Δθ, Δφ]ᵀ, the direction of eq. ol_sys__'s acceleration.
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_euler_angles(self.tilt.roll, self.tilt.pitch, self.yaw)
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().chain(self.velocity.iter()).all(|v| v.is_finite())
            && self.tilt.pitch.is_finite()
            && self.tilt.roll.is_finite()
            && self.yaw.is_finite()
    }
}

/// Wraps an angle to [−π, π).
pub(crate) fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// 1 − e^{−x}, accurate for small x.
fn one_minus_exp_neg(x: f64) -> f64 {
    -(-x).exp_m1()
}

/// The validated parameters of the model.
#[derive(Debug, Clone)]
pub(crate) struct Dynamics {
    attitude_tau: f64,
    vertical_tau: f64,
    saturation: TiltSaturation,
    drag: f64,
}

impl Dynamics {
    /// From a configuration already checked by [`crate::WorldConfig::validate`].
    pub(crate) fn new(cfg: &DynamicsConfig) -> Self {
        Self {
            attitude_tau: cfg.attitude_tau,
            vertical_tau: cfg.vertical_tau,
            saturation: TiltSaturation { max_abs_rad: cfg.max_tilt_deg.to_radians() },
            drag: cfg.drag,
        }
    }

    /// The tilt actually commanded: per-axis clamp to the saturation limit.
    pub(crate) fn saturate(&self, tilt: &Tilt) -> Tilt {
        self.saturation.apply(tilt).0
    }

    /// Advances `s` by `h` seconds under the (saturated) command `cmd` and the disturbance
    /// acceleration `d` (W, m/s²), both constant over the sub-step. Returns whether the ground
    /// clamp acted.
    ///
    /// # Errors
    /// [`WorldError::NonFiniteState`] (with index `i`) if the tilt or yaw became non-finite.
    pub(crate) fn substep(
        &self,
        i: usize,
        s: &mut DroneState,
        cmd: &FlightCommand,
        d: &Vector3<f64>,
        h: f64,
    ) -> Result<bool, WorldError> {
        let tau = self.attitude_tau;
        let (t0, tc) = (s.tilt, cmd.tilt);
        // Exact lag solution at time σ into the sub-step.
        let tilt_at = |sigma: f64| {
            let e = (-sigma / tau).exp();
            Tilt::new(tc.pitch + (t0.pitch - tc.pitch) * e, tc.roll + (t0.roll - tc.roll) * e)
        };
        let accel_at = |sigma: f64| {
            acceleration_from_tilt(&tilt_at(sigma), s.yaw + cmd.yaw_rate * sigma)
                .map_err(|_| WorldError::NonFiniteState(i))
        };
        let (a0, am, a1) = (accel_at(0.0)?, accel_at(h / 2.0)?, accel_at(h)?);

        // RK4 on (p_xy, v_xy); the forcing at the stage times is exact.
        let dxy = Vector2::new(d.x, d.y);
        let f = |a: &Vector2<f64>, v: &Vector2<f64>| a - self.drag * v + dxy;
        let p0 = s.position.xy();
        let v0 = s.velocity.xy();
        let k1v = f(&a0, &v0);
        let k1p = v0;
        let k2p = v0 + k1v * (h / 2.0);
        let k2v = f(&am, &k2p);
        let k3p = v0 + k2v * (h / 2.0);
        let k3v = f(&am, &k3p);
        let k4p = v0 + k3v * h;
        let k4v = f(&a1, &k4p);
        let v1 = v0 + (k1v + 2.0 * k2v + 2.0 * k3v + k4v) * (h / 6.0);
        let p1 = p0 + (k1p + 2.0 * k2p + 2.0 * k3p + k4p) * (h / 6.0);

        // Vertical, exact: a constant disturbance d_z acts like a command offset τ_z d_z.
        let tz = self.vertical_tau;
        let u = cmd.vertical_speed + tz * d.z;
        let decay = one_minus_exp_neg(h / tz);
        let vz0 = s.velocity.z;
        let mut z1 = s.position.z + u * h + (vz0 - u) * tz * decay;
        let mut vz1 = vz0 + (u - vz0) * decay;
        let clamped = z1 < 0.0;
        if clamped {
            z1 = 0.0;
            vz1 = vz1.max(0.0);
        }

        s.position = Vector3::new(p1.x, p1.y, z1);
        s.velocity = Vector3::new(v1.x, v1.y, vz1);
        s.tilt = tilt_at(h);
        s.yaw = wrap_angle(s.yaw + cmd.yaw_rate * h);
        Ok(clamped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_range() {
        for a in [-7.0, -PI, -1.0, 0.0, 1.0, PI, 7.0, 100.0] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!(((w - a) / TAU - ((w - a) / TAU).round()).abs() < 1e-12);
        }
    }

    #[test]
    fn attitude_signs_match_the_tilt_convention() {
        // Pitch > 0 (nose down) tilts the thrust axis toward +x at ψ = 0; roll > 0 toward −y.
        let mut s = DroneState::at_rest(Vector3::zeros(), 0.0);
        s.tilt = Tilt::new(0.1, 0.0);
        assert!((s.attitude() * Vector3::z()).x > 0.09);
        assert!((s.attitude() * Vector3::x()).z < -0.09, "nose down");
        s.tilt = Tilt::new(0.0, 0.1);
        assert!((s.attitude() * Vector3::z()).y < -0.09);
    }
}
