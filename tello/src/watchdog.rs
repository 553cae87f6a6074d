//! What ends a Tello flight besides the run: a pure state machine, fed once per tick, so every
//! rule is tested with made-up times (the link acts on its verdicts).

use serde::{Deserialize, Serialize};
use std::time::Instant;

/// The limits that end a flight (docs/hardware.md, "Safety behaviour"): in an experiment file,
/// the `[tello]` section's battery, temperature, lost-estimate and state-timeout fields.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SafetyLimits {
    /// Warn at this battery level, percent.
    pub battery_warn_pct: f64,
    /// Land at this battery level, percent.
    pub battery_land_pct: f64,
    /// Warn at this temperature (the state's `temph`), °C.
    pub temperature_warn_c: f64,
    /// Land at this temperature, °C.
    pub temperature_land_c: f64,
    /// Land when the estimate has been lost (no position measurement accepted and position
    /// standard deviation above `lost_std_m`) for this long, s.
    pub lost_land_s: f64,
    /// Position standard deviation that counts as lost, m.
    pub lost_std_m: f64,
    /// Land when no state datagram came for this long, s.
    pub state_timeout_s: f64,
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            battery_warn_pct: 20.0,
            battery_land_pct: 10.0,
            temperature_warn_c: 85.0,
            temperature_land_c: 90.0,
            lost_land_s: 5.0,
            lost_std_m: 1.0,
            state_timeout_s: 2.0,
        }
    }
}

/// The drone's latest state, as the watchdog needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Health {
    /// When it arrived.
    pub received: Instant,
    /// Battery, percent.
    pub battery_pct: f64,
    /// Highest temperature, °C.
    pub temperature_c: f64,
}

/// One tick's verdict.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Fly on.
    Fly,
    /// Fly on, and say this (once per condition).
    Warn(String),
    /// Land now, for this reason.
    Land(String),
}

/// The rules of docs/hardware.md, "Safety behaviour", with their [`SafetyLimits`].
#[derive(Debug, Clone)]
pub struct Watchdog {
    cfg: SafetyLimits,
    started: Instant,
    battery_warned: bool,
    temperature_warned: bool,
    lost_since: Option<Instant>,
}

impl Watchdog {
    /// A watchdog whose state timeout counts from `started` until the first state.
    pub fn new(limits: &SafetyLimits, started: Instant) -> Self {
        Self {
            cfg: *limits,
            started,
            battery_warned: false,
            temperature_warned: false,
            lost_since: None,
        }
    }

    /// Judges one tick at `now`: the latest state (`None` before any), the estimate's position
    /// standard deviation (m; NaN counts as lost) and whether a position was accepted.
    pub fn check(
        &mut self,
        now: Instant,
        health: Option<&Health>,
        position_std_m: f64,
        measured: bool,
    ) -> Verdict {
        let last = health.map_or(self.started, |h| h.received);
        if now.saturating_duration_since(last).as_secs_f64() > self.cfg.state_timeout_s {
            return Verdict::Land(format!("no state datagram for {} s", self.cfg.state_timeout_s));
        }
        let within = position_std_m <= self.cfg.lost_std_m;
        if measured || within {
            self.lost_since = None;
        } else {
            let since = *self.lost_since.get_or_insert(now);
            if now.saturating_duration_since(since).as_secs_f64() >= self.cfg.lost_land_s {
                return Verdict::Land(format!(
                    "estimate lost for {} s (position std {position_std_m:.2} m)",
                    self.cfg.lost_land_s
                ));
            }
        }
        let Some(h) = health else { return Verdict::Fly };
        if h.battery_pct <= self.cfg.battery_land_pct {
            return Verdict::Land(format!("battery at {} %", h.battery_pct));
        }
        if h.temperature_c >= self.cfg.temperature_land_c {
            return Verdict::Land(format!("temperature at {} °C", h.temperature_c));
        }
        if h.battery_pct <= self.cfg.battery_warn_pct && !self.battery_warned {
            self.battery_warned = true;
            return Verdict::Warn(format!("battery low: {} %", h.battery_pct));
        }
        if h.temperature_c >= self.cfg.temperature_warn_c && !self.temperature_warned {
            self.temperature_warned = true;
            return Verdict::Warn(format!("temperature high: {} °C", h.temperature_c));
        }
        Verdict::Fly
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn at(t0: Instant, s: f64) -> Instant {
        t0 + Duration::from_secs_f64(s)
    }

    fn healthy(received: Instant) -> Health {
        Health { received, battery_pct: 80.0, temperature_c: 60.0 }
    }

    fn lands(v: &Verdict, what: &str) -> bool {
        matches!(v, Verdict::Land(why) if why.contains(what))
    }

    #[test]
    fn state_silence_lands_after_the_timeout() {
        let t0 = Instant::now();
        let cfg = SafetyLimits::default(); // state_timeout_s = 2
        let mut w = Watchdog::new(&cfg, t0);
        assert_eq!(
            w.check(at(t0, 1.9), None, 0.1, true),
            Verdict::Fly,
            "no state yet, within the timeout"
        );
        assert!(lands(&w.check(at(t0, 2.1), None, 0.1, true), "no state datagram"));
        let mut w = Watchdog::new(&cfg, t0);
        let h = healthy(at(t0, 5.0));
        assert_eq!(w.check(at(t0, 6.9), Some(&h), 0.1, true), Verdict::Fly);
        assert!(lands(&w.check(at(t0, 7.1), Some(&h), 0.1, true), "no state datagram for 2 s"));
    }

    #[test]
    fn a_lost_estimate_lands_only_when_it_stays_lost() {
        let t0 = Instant::now();
        let cfg = SafetyLimits {
            lost_land_s: 1.0,
            lost_std_m: 0.5,
            state_timeout_s: 100.0,
            ..Default::default()
        };
        let mut w = Watchdog::new(&cfg, t0);
        let h = healthy(t0);
        // Unmeasured but still precise: not lost.
        assert_eq!(w.check(at(t0, 0.0), Some(&h), 0.4, false), Verdict::Fly);
        // Imprecise and unmeasured from 1 s; a measurement at 1.8 s resets the clock.
        assert_eq!(w.check(at(t0, 1.0), Some(&h), 0.6, false), Verdict::Fly);
        assert_eq!(w.check(at(t0, 1.8), Some(&h), 0.9, true), Verdict::Fly);
        assert_eq!(w.check(at(t0, 2.0), Some(&h), 0.9, false), Verdict::Fly);
        assert_eq!(w.check(at(t0, 2.9), Some(&h), 0.9, false), Verdict::Fly);
        assert!(lands(&w.check(at(t0, 3.0), Some(&h), 0.9, false), "estimate lost for 1 s"));
        // NaN is never "within".
        let mut w = Watchdog::new(&cfg, t0);
        assert_eq!(w.check(at(t0, 0.0), Some(&h), f64::NAN, false), Verdict::Fly);
        assert!(lands(&w.check(at(t0, 1.0), Some(&h), f64::NAN, false), "estimate lost"));
    }

    #[test]
    fn battery_and_temperature_warn_once_then_land() {
        let t0 = Instant::now();
        let cfg = SafetyLimits { state_timeout_s: 100.0, ..Default::default() }; // 20/10 %, 85/90 °C
        let mut w = Watchdog::new(&cfg, t0);
        let mut h = healthy(t0);
        h.battery_pct = 19.0;
        assert!(
            matches!(w.check(t0, Some(&h), 0.1, true), Verdict::Warn(m) if m.contains("battery low: 19"))
        );
        assert_eq!(w.check(t0, Some(&h), 0.1, true), Verdict::Fly, "warned once");
        h.temperature_c = 86.0;
        assert!(
            matches!(w.check(t0, Some(&h), 0.1, true), Verdict::Warn(m) if m.contains("temperature high"))
        );
        h.temperature_c = 90.0;
        assert!(lands(&w.check(t0, Some(&h), 0.1, true), "temperature at 90"));
        h.temperature_c = 60.0;
        h.battery_pct = 10.0;
        assert!(lands(&w.check(t0, Some(&h), 0.1, true), "battery at 10 %"));
    }
}
