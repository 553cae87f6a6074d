//! The Tello state string (`mid:-1;x:-100;…;agz:-1010.00;\r\n`, to port 8890) both ways, and
//! its conversion to SI units and the FLU world frame of DESIGN.md.
//!
//! Frames. A Tello has no compass: its yaw and its speeds refer to the heading it had when it
//! started, in the SDK's forward-right-down axes (pitch > 0 nose up, yaw > 0 clockwise from
//! above, vgz > 0 down). Given that start heading ψ₀ in W (the robot's configured `yaw`),
//! [`TelloState::to_si`] returns ψ = ψ₀ − yaw, our Δθ = −pitch (nose down > 0), Δφ = roll and
//! v_W = R_z(ψ₀) [vgx, −vgy, −vgz] / 10. [`SiState::to_sdk`] is the inverse, with the SDK's
//! integer rounding; the virtual Tello sends what it returns.

use nalgebra::{UnitQuaternion, Vector3};
use std::fmt;
use thiserror::Error;

/// Standard gravity, m/s² (the accelerations are in thousandths of g).
const G: f64 = 9.806_65;
/// Longest state datagram accepted; a real one is about 150 bytes.
pub const MAX_STATE_LEN: usize = 1024;
/// `tof` reads this (or more) when the ground is out of the sensor's range.
pub const TOF_INVALID_CM: f64 = 6553.0;

/// One state datagram in the SDK's own units, as sent.
#[derive(Debug, Clone, PartialEq)]
pub struct TelloState {
    /// Mission pad id, −1 (or −2) when none; `None` on firmware without pads.
    pub mid: Option<i32>,
    /// Position over the pad, cm (−100 when none); `None` without pads.
    pub pad_xyz: Option<[f64; 3]>,
    /// Attitude over the pad, degrees; `None` without pads.
    pub mpry: Option<[f64; 3]>,
    /// Pitch, degrees, nose up > 0.
    pub pitch: f64,
    /// Roll, degrees, right side down > 0.
    pub roll: f64,
    /// Yaw since start, degrees, clockwise from above > 0.
    pub yaw: f64,
    /// Speed on the start heading's forward axis, dm/s.
    pub vgx: f64,
    /// Speed on its right axis, dm/s.
    pub vgy: f64,
    /// Speed on its down axis, dm/s.
    pub vgz: f64,
    /// Lowest temperature, °C.
    pub templ: f64,
    /// Highest temperature, °C.
    pub temph: f64,
    /// Time-of-flight distance to the ground, cm (≥ 6553 when out of range).
    pub tof: f64,
    /// Height since takeoff, cm.
    pub h: f64,
    /// Battery, percent.
    pub bat: f64,
    /// Barometer altitude, m.
    pub baro: f64,
    /// Motor time, s.
    pub time: f64,
    /// Acceleration on the body's forward-right-down axes, thousandths of g (agz ≈ −1000 at rest).
    pub ag: [f64; 3],
}

/// A state datagram that cannot be used. Each variant names what was wrong; the listener counts
/// them by [`StateError::reason`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StateError {
    /// Longer than [`MAX_STATE_LEN`].
    #[error("state datagram of {0} bytes (longest accepted {MAX_STATE_LEN})")]
    Oversized(usize),
    /// Not UTF-8 text.
    #[error("state datagram is not UTF-8 text")]
    NotText,
    /// A piece without `:`.
    #[error("state field {0:?} has no ':'")]
    Malformed(String),
    /// A required field is absent: a truncated datagram, or not a state string at all.
    #[error("state has no {0:?} field (truncated?)")]
    Missing(&'static str),
    /// A value that is not a finite number.
    #[error("state field {field:?} = {value:?} is not a finite number")]
    BadValue {
        /// The key.
        field: String,
        /// Its text.
        value: String,
    },
    /// The same key twice.
    #[error("state field {0:?} appears twice")]
    Duplicate(String),
}

impl StateError {
    /// A short counter name for the rejection.
    pub fn reason(&self) -> &'static str {
        match self {
            StateError::Oversized(_) => "oversized",
            StateError::NotText => "not_text",
            StateError::Malformed(_) => "malformed",
            StateError::Missing(_) => "truncated",
            StateError::BadValue { .. } => "bad_value",
            StateError::Duplicate(_) => "duplicate_field",
        }
    }
}

const REQUIRED: [&str; 16] = [
    "pitch", "roll", "yaw", "vgx", "vgy", "vgz", "templ", "temph", "tof", "h", "bat", "baro",
    "time", "agx", "agy", "agz",
];
const PAD: [&str; 5] = ["mid", "x", "y", "z", "mpry"];

fn finite(field: &str, text: &str) -> Result<f64, StateError> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| StateError::BadValue { field: field.to_owned(), value: text.to_owned() })
}

impl TelloState {
    /// Reads one datagram. Accepts the SDK 2.0 and 3.0 forms (with or without the mission-pad
    /// fields), integers or decimals anywhere, a missing trailing `;` or `\r\n`; returns the
    /// unknown keys beside the state, so the caller can count them.
    ///
    /// # Errors
    /// [`StateError`]; a datagram cut short fails on its first missing field.
    pub fn parse(datagram: &[u8]) -> Result<(TelloState, Vec<String>), StateError> {
        if datagram.len() > MAX_STATE_LEN {
            return Err(StateError::Oversized(datagram.len()));
        }
        let text = std::str::from_utf8(datagram).map_err(|_| StateError::NotText)?;
        let mut values = [None::<f64>; 16];
        let mut pad: [Option<&str>; 5] = [None; 5];
        let mut unknown = Vec::new();
        for piece in text.trim().split(';').map(str::trim).filter(|p| !p.is_empty()) {
            let (key, value) =
                piece.split_once(':').ok_or_else(|| StateError::Malformed(piece.to_owned()))?;
            if let Some(i) = REQUIRED.iter().position(|k| *k == key) {
                if values[i].replace(finite(key, value)?).is_some() {
                    return Err(StateError::Duplicate(key.to_owned()));
                }
            } else if let Some(i) = PAD.iter().position(|k| *k == key) {
                if pad[i].replace(value).is_some() {
                    return Err(StateError::Duplicate(key.to_owned()));
                }
            } else {
                unknown.push(key.to_owned());
            }
        }
        let mut v = [0.0; 16];
        for (i, slot) in values.iter().enumerate() {
            v[i] = slot.ok_or(StateError::Missing(REQUIRED[i]))?;
        }
        let mid = match pad[0] {
            Some(m) => {
                let f = finite("mid", m)?;
                Some(f as i32)
            }
            None => None,
        };
        let pad_xyz = match (pad[1], pad[2], pad[3]) {
            (Some(x), Some(y), Some(z)) => {
                Some([finite("x", x)?, finite("y", y)?, finite("z", z)?])
            }
            _ => None,
        };
        let mpry = match pad[4] {
            Some(m) => {
                let parts: Vec<&str> = m.split(',').collect();
                if parts.len() != 3 {
                    return Err(StateError::BadValue { field: "mpry".into(), value: m.to_owned() });
                }
                Some([
                    finite("mpry", parts[0])?,
                    finite("mpry", parts[1])?,
                    finite("mpry", parts[2])?,
                ])
            }
            None => None,
        };
        Ok((
            TelloState {
                mid,
                pad_xyz,
                mpry,
                pitch: v[0],
                roll: v[1],
                yaw: v[2],
                vgx: v[3],
                vgy: v[4],
                vgz: v[5],
                templ: v[6],
                temph: v[7],
                tof: v[8],
                h: v[9],
                bat: v[10],
                baro: v[11],
                time: v[12],
                ag: [v[13], v[14], v[15]],
            },
            unknown,
        ))
    }

    /// The state in SI units and W's FLU axes, for a drone that started facing `start_yaw` (rad).
    pub fn to_si(&self, start_yaw: f64) -> SiState {
        let yaw = start_yaw - self.yaw.to_radians();
        let pitch = -self.pitch.to_radians();
        let roll = self.roll.to_radians();
        let v_start = Vector3::new(self.vgx, -self.vgy, -self.vgz) * 0.1;
        let velocity = UnitQuaternion::from_euler_angles(0.0, 0.0, start_yaw) * v_start;
        SiState {
            attitude: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            velocity,
            height_m: self.h * 0.01,
            tof_m: (self.tof < TOF_INVALID_CM && self.tof >= 0.0).then_some(self.tof * 0.01),
            battery_pct: self.bat,
            temperature_c: [self.templ, self.temph],
            baro_m: self.baro,
            motor_time_s: self.time,
            specific_force: Vector3::new(self.ag[0], -self.ag[1], -self.ag[2]) * (G / 1000.0),
            mission_pad: self.mid.filter(|m| *m >= 0),
        }
    }
}

impl fmt::Display for TelloState {
    /// The SDK 3.0 form a Tello EDU sends, integers where it sends integers, ending `;\r\n`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = |v: f64| v.round() as i64;
        if let Some(mid) = self.mid {
            let [x, y, z] = self.pad_xyz.unwrap_or([-100.0; 3]);
            let [mp, mr, my] = self.mpry.unwrap_or([0.0; 3]);
            write!(
                f,
                "mid:{mid};x:{};y:{};z:{};mpry:{},{},{};",
                r(x),
                r(y),
                r(z),
                r(mp),
                r(mr),
                r(my)
            )?;
        }
        write!(
            f,
            "pitch:{};roll:{};yaw:{};vgx:{};vgy:{};vgz:{};templ:{};temph:{};tof:{};h:{};bat:{};baro:{:.2};time:{};agx:{:.2};agy:{:.2};agz:{:.2};\r\n",
            r(self.pitch),
            r(self.roll),
            r(self.yaw),
            r(self.vgx),
            r(self.vgy),
            r(self.vgz),
            r(self.templ),
            r(self.temph),
            r(self.tof),
            r(self.h),
            r(self.bat),
            self.baro,
            r(self.time),
            self.ag[0],
            self.ag[1],
            self.ag[2],
        )
    }
}

/// A state in SI units, W's FLU axes (z up).
#[derive(Debug, Clone, PartialEq)]
pub struct SiState {
    /// Body → W, R_z(ψ) R_y(Δθ) R_x(Δφ).
    pub attitude: UnitQuaternion<f64>,
    /// Velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// Height since takeoff, m.
    pub height_m: f64,
    /// Distance to the ground, m; `None` when out of range.
    pub tof_m: Option<f64>,
    /// Battery, percent.
    pub battery_pct: f64,
    /// Lowest and highest temperature, °C.
    pub temperature_c: [f64; 2],
    /// Barometer altitude, m.
    pub baro_m: f64,
    /// Motor time, s.
    pub motor_time_s: f64,
    /// Specific force on the body's FLU axes, m/s² (+g on z at rest).
    pub specific_force: Vector3<f64>,
    /// Mission pad in view.
    pub mission_pad: Option<i32>,
}

impl SiState {
    /// The height a range-finder-based altitude loop should use: the time-of-flight reading,
    /// else the height since takeoff.
    pub fn height(&self) -> f64 {
        self.tof_m.unwrap_or(self.height_m)
    }

    /// The state string a Tello that started facing `start_yaw` would send, rounded as the SDK
    /// rounds (degrees, dm/s and cm are integers).
    pub fn to_sdk(&self, start_yaw: f64) -> TelloState {
        let (roll, pitch, yaw) = self.attitude.euler_angles();
        let v_start =
            UnitQuaternion::from_euler_angles(0.0, 0.0, -start_yaw) * self.velocity * 10.0;
        let yaw_deg = wrap_deg((start_yaw - yaw).to_degrees());
        let a = self.specific_force * (1000.0 / G);
        TelloState {
            mid: Some(self.mission_pad.unwrap_or(-1)),
            pad_xyz: Some([-100.0; 3]),
            mpry: Some([0.0; 3]),
            pitch: (-pitch.to_degrees()).round(),
            roll: roll.to_degrees().round(),
            yaw: yaw_deg.round(),
            vgx: v_start.x.round(),
            vgy: (-v_start.y).round(),
            vgz: (-v_start.z).round(),
            templ: self.temperature_c[0].round(),
            temph: self.temperature_c[1].round(),
            tof: self.tof_m.map_or(TOF_INVALID_CM, |t| (t * 100.0).round()),
            h: (self.height_m * 100.0).round(),
            bat: self.battery_pct.round(),
            baro: (self.baro_m * 100.0).round() / 100.0,
            time: self.motor_time_s.round(),
            ag: [
                (a.x * 100.0).round() / 100.0,
                (-a.y * 100.0).round() / 100.0,
                (-a.z * 100.0).round() / 100.0,
            ],
        }
    }
}

/// An angle in degrees wrapped to (−180, 180].
fn wrap_deg(d: f64) -> f64 {
    let w = (d + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REFERENCE: &[u8] = b"mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:0;roll:1;yaw:28;vgx:5;vgy:0;vgz:0;templ:69;temph:72;tof:6553;h:80;bat:83;baro:-64.11;time:41;agx:-5.00;agy:-26.00;agz:-1010.00\r\n";

    #[test]
    fn parses_the_reference_string() {
        let (s, unknown) = TelloState::parse(REFERENCE).expect("reference string");
        assert!(unknown.is_empty());
        assert_eq!(s.mid, Some(-1));
        assert_eq!(s.pad_xyz, Some([-100.0; 3]));
        assert_eq!((s.pitch, s.roll, s.yaw), (0.0, 1.0, 28.0));
        assert_eq!((s.vgx, s.bat, s.tof, s.h, s.baro), (5.0, 83.0, 6553.0, 80.0, -64.11));
        assert_eq!(s.ag, [-5.0, -26.0, -1010.0]);
        let si = s.to_si(0.0);
        assert!((si.velocity - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12, "5 dm/s forward");
        assert_eq!(si.tof_m, None, "6553 means out of range");
        assert!((si.height() - 0.8).abs() < 1e-12, "falls back to h");
        // 1010 thousandths of g up, on FLU's z.
        assert!((si.specific_force.z - 1.010 * G).abs() < 1e-9);
        // 28° clockwise from a start heading of 0 is ψ = −28° in FLU.
        let (roll, pitch, yaw) = si.attitude.euler_angles();
        assert!((yaw + 28f64.to_radians()).abs() < 1e-12);
        assert!((roll - 1f64.to_radians()).abs() < 1e-12 && pitch.abs() < 1e-12);
    }

    #[test]
    fn older_firmware_and_unknown_keys() {
        let old = b"pitch:-3;roll:0;yaw:-90;vgx:0;vgy:-2;vgz:1;templ:60;temph:63;tof:42;h:40;bat:55;baro:12.5;time:7;agx:0.00;agy:0.00;agz:-998.00;";
        let (s, unknown) = TelloState::parse(old).expect("SDK 2.0 form without pads");
        assert!(unknown.is_empty());
        assert_eq!((s.mid, s.pad_xyz, s.mpry), (None, None, None));
        let with_extra = b"pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:1;temph:2;tof:10;h:0;bat:99;baro:0;time:0;agx:0;agy:0;agz:-1000;wind:3;fw:2.1";
        let (_, unknown) = TelloState::parse(with_extra).expect("unknown keys are kept aside");
        assert_eq!(unknown, ["wind", "fw"]);
        let si = TelloState::parse(old).expect("old").0.to_si(0.0);
        // vgy −2 dm/s (left) is +0.2 m/s on FLU's y; vgz 1 (down) is −0.1 m/s on z.
        assert!((si.velocity - Vector3::new(0.0, 0.2, -0.1)).norm() < 1e-12);
        assert_eq!(si.tof_m, Some(0.42));
    }

    #[test]
    fn bad_datagrams_are_typed() {
        let cut = &REFERENCE[..REFERENCE.len() / 2];
        assert!(matches!(TelloState::parse(cut), Err(StateError::Missing(_))));
        assert!(matches!(TelloState::parse(b""), Err(StateError::Missing("pitch"))));
        assert!(matches!(TelloState::parse(b"hello world"), Err(StateError::Malformed(_))));
        assert!(matches!(TelloState::parse(&[0xff, 0xfe, 0x00]), Err(StateError::NotText)));
        assert!(matches!(TelloState::parse(&vec![b'a'; 2000]), Err(StateError::Oversized(2000))));
        let nan = String::from_utf8_lossy(REFERENCE).replace("bat:83", "bat:NaN");
        assert!(matches!(TelloState::parse(nan.as_bytes()), Err(StateError::BadValue { .. })));
        let twice = String::from_utf8_lossy(REFERENCE).replace("bat:83", "bat:83;bat:82");
        assert!(matches!(TelloState::parse(twice.as_bytes()), Err(StateError::Duplicate(_))));
        let mpry = String::from_utf8_lossy(REFERENCE).replace("mpry:0,0,0", "mpry:0,0");
        assert!(matches!(TelloState::parse(mpry.as_bytes()), Err(StateError::BadValue { .. })));
        assert_eq!(StateError::Missing("h").reason(), "truncated");
    }

    #[test]
    fn si_to_sdk_and_back_within_the_sdk_rounding() {
        let start_yaw = 0.6;
        let si = SiState {
            attitude: UnitQuaternion::from_euler_angles(0.05, -0.08, 2.0),
            velocity: Vector3::new(0.43, -0.27, 0.12),
            height_m: 0.734,
            tof_m: Some(0.71),
            battery_pct: 76.0,
            temperature_c: [61.0, 64.0],
            baro_m: 101.37,
            motor_time_s: 42.0,
            specific_force: Vector3::new(0.1, -0.2, 9.8),
            mission_pad: None,
        };
        let text = si.to_sdk(start_yaw).to_string();
        assert!(text.ends_with(";\r\n") && text.starts_with("mid:-1;x:-100;"), "{text}");
        let back = TelloState::parse(text.as_bytes()).expect("own output").0.to_si(start_yaw);
        // Integer degrees and dm/s: half a unit each way, rotated.
        assert!(back.attitude.angle_to(&si.attitude) < 1.5f64.to_radians());
        assert!((back.velocity - si.velocity).norm() < 0.05 * 3f64.sqrt() + 1e-9);
        assert!((back.height_m - si.height_m).abs() <= 0.005 + 1e-12);
        assert_eq!(back.tof_m, Some(0.71));
        assert!((back.specific_force - si.specific_force).norm() < 1e-3);
        // Nose down in FLU is a negative SDK pitch.
        let nose_down =
            SiState { attitude: UnitQuaternion::from_euler_angles(0.0, 0.1, 0.0), ..si.clone() };
        assert!(nose_down.to_sdk(0.0).pitch < 0.0);
    }

    #[test]
    fn yaw_wraps() {
        assert_eq!(wrap_deg(190.0), -170.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(45.0), 45.0);
    }
}
