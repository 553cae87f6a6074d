//! Tello SDK commands as typed values: their text both ways ([`std::fmt::Display`] writes what
//! goes in the datagram, [`std::str::FromStr`] reads it back, which the virtual Tello uses), the
//! SDK's ranges checked on both sides, and the drone's replies.

use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// The read commands (`battery?` …); the reply is the value as text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Query {
    /// `speed?`: the speed set with `speed`, cm/s.
    Speed,
    /// `battery?`: percent.
    Battery,
    /// `time?`: motor time, s.
    Time,
    /// `wifi?`: Wi-Fi SNR.
    Wifi,
    /// `sdk?`: SDK version.
    Sdk,
    /// `sn?`: serial number.
    Serial,
    /// `hardware?` (SDK 3.0).
    Hardware,
    /// `wifiversion?` (SDK 3.0).
    WifiVersion,
    /// `ap?` (SDK 3.0): the access point it joins.
    Ap,
    /// `ssid?` (SDK 3.0).
    Ssid,
    /// `height?` (SDK 1.3, still answered): height, dm.
    Height,
    /// `temp?` (SDK 1.3): temperature, °C.
    Temperature,
    /// `attitude?` (SDK 1.3): `pitch:…;roll:…;yaw:…;`, degrees.
    Attitude,
    /// `baro?` (SDK 1.3): barometer, m.
    Barometer,
    /// `tof?` (SDK 1.3): distance to the ground, `…mm`.
    Tof,
    /// `acceleration?` (SDK 1.3): `agx:…;agy:…;agz:…;`, thousandths of g.
    Acceleration,
}

const QUERIES: [(Query, &str); 16] = [
    (Query::Speed, "speed?"),
    (Query::Battery, "battery?"),
    (Query::Time, "time?"),
    (Query::Wifi, "wifi?"),
    (Query::Sdk, "sdk?"),
    (Query::Serial, "sn?"),
    (Query::Hardware, "hardware?"),
    (Query::WifiVersion, "wifiversion?"),
    (Query::Ap, "ap?"),
    (Query::Ssid, "ssid?"),
    (Query::Height, "height?"),
    (Query::Temperature, "temp?"),
    (Query::Attitude, "attitude?"),
    (Query::Barometer, "baro?"),
    (Query::Tof, "tof?"),
    (Query::Acceleration, "acceleration?"),
];

/// A direction of the `up`/`down`/… move commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Direction {
    Up,
    Down,
    Left,
    Right,
    Forward,
    Back,
}

const DIRECTIONS: [(Direction, &str); 6] = [
    (Direction::Up, "up"),
    (Direction::Down, "down"),
    (Direction::Left, "left"),
    (Direction::Right, "right"),
    (Direction::Forward, "forward"),
    (Direction::Back, "back"),
];

/// `setfps` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[allow(missing_docs)]
pub enum Fps {
    Low,
    Middle,
    High,
}

/// One SDK command. Build it, [`Command::validate`] it (the driver does), send its text.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Command {
    /// `command`: enter SDK mode; must come first.
    Sdk,
    /// `takeoff`.
    Takeoff,
    /// `land`.
    Land,
    /// `emergency`: motors off at once.
    Emergency,
    /// `stop`: hover where it is.
    Stop,
    /// `streamon`.
    StreamOn,
    /// `streamoff`.
    StreamOff,
    /// `motoron` (SDK 3.0).
    MotorOn,
    /// `motoroff` (SDK 3.0).
    MotorOff,
    /// `up|down|left|right|forward|back <20..500 cm>`.
    Move(Direction, u16),
    /// `cw <1..360>` (clockwise seen from above) or `ccw`, degrees.
    Rotate {
        /// Clockwise seen from above (`cw`).
        clockwise: bool,
        /// Degrees, 1..=360.
        degrees: u16,
    },
    /// `flip <l|r|f|b>`.
    Flip(char),
    /// `go x y z speed`: cm in −500..500 (not all within ±20), speed 10..100 cm/s.
    Go([i16; 3], u8),
    /// `speed <10..100>` cm/s.
    Speed(u8),
    /// `rc roll pitch throttle yaw`, each −100..100; no reply.
    Rc([i8; 4]),
    /// `wifi <ssid> <pwd>`: the drone's own network.
    Wifi(String, String),
    /// `ap <ssid> <pwd>` (EDU): join an access point, then reboot.
    Ap(String, String),
    /// `port <state port> <video port>` (SDK 3.0).
    Port(u16, u16),
    /// `setfps <low|middle|high>` (SDK 3.0).
    SetFps(Fps),
    /// `setbitrate <0..5>` (SDK 3.0; 0 = auto, 1..5 Mbit/s).
    SetBitrate(u8),
    /// `setresolution <low|high>` (SDK 3.0; high = 720p).
    SetResolution {
        /// `high`.
        high: bool,
    },
    /// A read command.
    Read(Query),
}

/// A command that is not valid SDK text or whose values are out of the SDK's range.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CommandError {
    /// Empty datagram.
    #[error("empty command")]
    Empty,
    /// Not a command the SDK has.
    #[error("unknown command {0:?}")]
    Unknown(String),
    /// Wrong number of arguments.
    #[error("{command}: expected {expected} argument(s), got {got}")]
    Arity {
        /// The command word.
        command: String,
        /// How many it takes.
        expected: usize,
        /// How many came.
        got: usize,
    },
    /// An argument that does not parse or is out of range.
    #[error("{command}: {what} {value:?} is not {range}")]
    Argument {
        /// The command word.
        command: String,
        /// Which argument.
        what: &'static str,
        /// What was given.
        value: String,
        /// What is allowed.
        range: &'static str,
    },
}

/// Longest SSID, bytes (IEEE 802.11).
pub const MAX_SSID_LEN: usize = 32;
/// Longest WPA2 passphrase, bytes.
pub const MAX_PASSWORD_LEN: usize = 63;

/// How a command is answered: its reply kind, whether resending it is harmless, how long the
/// drone may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// No reply (`rc`).
    None,
    /// `ok` or `error …`.
    OkOrError,
    /// A value (read commands).
    Value,
}

impl Command {
    /// The reply this command gets.
    pub fn answer(&self) -> Answer {
        match self {
            Command::Rc(_) => Answer::None,
            Command::Read(_) => Answer::Value,
            _ => Answer::OkOrError,
        }
    }

    /// Whether sending it again after a lost reply cannot make the drone do more than once
    /// what was asked: reads, settings, `command`, `land`, `emergency`, `stop`, `takeoff` (a
    /// flying Tello refuses it). Moves, rotations, flips and `go` are not: a lost reply may
    /// be a move already made.
    pub fn idempotent(&self) -> bool {
        !matches!(
            self,
            Command::Move(..) | Command::Rotate { .. } | Command::Flip(_) | Command::Go(..)
        )
    }

    /// Whether the reply comes only once the manoeuvre is over (seconds, not milliseconds).
    pub fn is_manoeuvre(&self) -> bool {
        matches!(
            self,
            Command::Takeoff
                | Command::Land
                | Command::Move(..)
                | Command::Rotate { .. }
                | Command::Flip(_)
                | Command::Go(..)
        )
    }

    /// Checks every value against the SDK's range.
    ///
    /// # Errors
    /// [`CommandError::Argument`] naming the command and the value.
    pub fn validate(&self) -> Result<(), CommandError> {
        let bad = |what, value: String, range| {
            Err(CommandError::Argument { command: self.word().to_owned(), what, value, range })
        };
        match self {
            Command::Move(_, cm) if !(20..=500).contains(cm) => {
                bad("distance", cm.to_string(), "20..=500 cm")
            }
            Command::Rotate { degrees, .. } if !(1..=360).contains(degrees) => {
                bad("angle", degrees.to_string(), "1..=360 degrees")
            }
            Command::Flip(c) if !"lrfb".contains(*c) => {
                bad("direction", c.to_string(), "one of l, r, f, b")
            }
            Command::Go(xyz, speed) => {
                if let Some(v) = xyz.iter().find(|v| !(-500..=500).contains(*v)) {
                    bad("coordinate", v.to_string(), "-500..=500 cm")
                } else if xyz.iter().all(|v| (-20..=20).contains(v)) {
                    bad("target", format!("{xyz:?}"), "outside ±20 cm on some axis")
                } else if !(10..=100).contains(speed) {
                    bad("speed", speed.to_string(), "10..=100 cm/s")
                } else {
                    Ok(())
                }
            }
            Command::Speed(s) if !(10..=100).contains(s) => {
                bad("speed", s.to_string(), "10..=100 cm/s")
            }
            Command::Rc(rc) if rc.iter().any(|c| !(-100..=100).contains(c)) => {
                bad("channel", format!("{rc:?}"), "-100..=100 percent")
            }
            Command::Wifi(ssid, pwd) | Command::Ap(ssid, pwd) => {
                // A drone echoes the SSID back (`wifi?`, and a virtual Tello's `ap?`): it must
                // fit a reply, which holds no control characters (Reply::parse).
                let word = |s: &str| !s.contains(|c: char| c.is_whitespace() || c.is_control());
                if ssid.is_empty() || ssid.len() > MAX_SSID_LEN || !word(ssid) {
                    bad(
                        "ssid",
                        ssid.escape_debug().to_string(),
                        "1 to 32 bytes, no spaces or control characters",
                    )
                } else if pwd.len() > MAX_PASSWORD_LEN || !word(pwd) {
                    bad(
                        "password",
                        "…".to_owned(),
                        "at most 63 bytes, no spaces or control characters",
                    )
                } else {
                    Ok(())
                }
            }
            Command::Port(s, v) if *s == 0 || *v == 0 => {
                bad("port", format!("{s} {v}"), "1..=65535")
            }
            Command::SetBitrate(b) if *b > 5 => bad("bitrate", b.to_string(), "0..=5"),
            _ => Ok(()),
        }
    }

    /// The command word (`takeoff`, `rc`, `battery?` …).
    pub fn word(&self) -> &'static str {
        match self {
            Command::Sdk => "command",
            Command::Takeoff => "takeoff",
            Command::Land => "land",
            Command::Emergency => "emergency",
            Command::Stop => "stop",
            Command::StreamOn => "streamon",
            Command::StreamOff => "streamoff",
            Command::MotorOn => "motoron",
            Command::MotorOff => "motoroff",
            Command::Move(d, _) => {
                DIRECTIONS.iter().find(|(x, _)| x == d).map_or("move", |(_, w)| w)
            }
            Command::Rotate { clockwise: true, .. } => "cw",
            Command::Rotate { clockwise: false, .. } => "ccw",
            Command::Flip(_) => "flip",
            Command::Go(..) => "go",
            Command::Speed(_) => "speed",
            Command::Rc(_) => "rc",
            Command::Wifi(..) => "wifi",
            Command::Ap(..) => "ap",
            Command::Port(..) => "port",
            Command::SetFps(_) => "setfps",
            Command::SetBitrate(_) => "setbitrate",
            Command::SetResolution { .. } => "setresolution",
            Command::Read(q) => QUERIES.iter().find(|(x, _)| x == q).map_or("?", |(_, w)| w),
        }
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let w = self.word();
        match self {
            Command::Move(_, cm) => write!(f, "{w} {cm}"),
            Command::Rotate { degrees, .. } => write!(f, "{w} {degrees}"),
            Command::Flip(c) => write!(f, "{w} {c}"),
            Command::Go([x, y, z], s) => write!(f, "{w} {x} {y} {z} {s}"),
            Command::Speed(s) => write!(f, "{w} {s}"),
            Command::Rc([a, b, c, d]) => write!(f, "{w} {a} {b} {c} {d}"),
            Command::Wifi(s, p) | Command::Ap(s, p) => write!(f, "{w} {s} {p}"),
            Command::Port(s, v) => write!(f, "{w} {s} {v}"),
            Command::SetFps(fps) => {
                let v = match fps {
                    Fps::Low => "low",
                    Fps::Middle => "middle",
                    Fps::High => "high",
                };
                write!(f, "{w} {v}")
            }
            Command::SetBitrate(b) => write!(f, "{w} {b}"),
            Command::SetResolution { high } => {
                write!(f, "{w} {}", if *high { "high" } else { "low" })
            }
            _ => f.write_str(w),
        }
    }
}

fn number<T: FromStr>(
    command: &str,
    what: &'static str,
    s: &str,
    range: &'static str,
) -> Result<T, CommandError> {
    s.parse().map_err(|_| CommandError::Argument {
        command: command.to_owned(),
        what,
        value: s.to_owned(),
        range,
    })
}

impl FromStr for Command {
    type Err = CommandError;

    /// Reads SDK text (surrounding whitespace and a trailing `\r\n` allowed) and checks the
    /// ranges, as a Tello does before it answers `ok` or `error`.
    fn from_str(text: &str) -> Result<Self, CommandError> {
        let mut words = text.split_whitespace();
        let word = words.next().ok_or(CommandError::Empty)?;
        let w = Words { word, args: words.collect() };
        let cmd = if let Some(c) = w.plain()? {
            c
        } else if let Some(c) = w.motion()? {
            c
        } else if let Some(c) = w.setting()? {
            c
        } else {
            w.read_or_move()?
        };
        cmd.validate()?;
        Ok(cmd)
    }
}

/// One line of SDK text split into its command word and arguments, with the argument checks
/// every command shares (count, integers, ranges), each failing with the error a Tello gives.
struct Words<'a> {
    word: &'a str,
    args: Vec<&'a str>,
}

impl Words<'_> {
    /// The command takes exactly `n` arguments.
    fn arity(&self, n: usize) -> Result<(), CommandError> {
        if self.args.len() == n {
            Ok(())
        } else {
            Err(CommandError::Arity {
                command: self.word.to_owned(),
                expected: n,
                got: self.args.len(),
            })
        }
    }

    /// Argument `i` as an integer (`what` names it in the error).
    fn int(&self, i: usize, what: &'static str) -> Result<i64, CommandError> {
        number::<i64>(self.word, what, self.args[i], "an integer")
    }

    /// The error for argument `what`, given as `value`, outside `range`.
    fn out_of_range(&self, what: &'static str, value: String, range: &'static str) -> CommandError {
        CommandError::Argument { command: self.word.to_owned(), what, value, range }
    }

    /// An integer argument that must fit a `u16` (`range` is what the error says it should be).
    fn small(&self, v: i64, what: &'static str, range: &'static str) -> Result<u16, CommandError> {
        u16::try_from(v).map_err(|_| self.out_of_range(what, v.to_string(), range))
    }

    /// The commands without arguments; None for another word.
    fn plain(&self) -> Result<Option<Command>, CommandError> {
        let c = match self.word {
            "command" => Command::Sdk,
            "takeoff" => Command::Takeoff,
            "land" => Command::Land,
            "emergency" => Command::Emergency,
            "stop" => Command::Stop,
            "streamon" => Command::StreamOn,
            "streamoff" => Command::StreamOff,
            "motoron" => Command::MotorOn,
            "motoroff" => Command::MotorOff,
            _ => return Ok(None),
        };
        self.arity(0)?;
        Ok(Some(c))
    }

    /// The flying commands with arguments (rotate, flip, go, speed, rc); None for another word.
    fn motion(&self) -> Result<Option<Command>, CommandError> {
        let (word, args) = (self.word, &self.args);
        let cmd = match word {
            "cw" | "ccw" => {
                self.arity(1)?;
                let degrees = self.small(self.int(0, "angle")?, "angle", "1..=360 degrees")?;
                Command::Rotate { clockwise: word == "cw", degrees }
            }
            "flip" => {
                self.arity(1)?;
                let mut chars = args[0].chars();
                match (chars.next(), chars.next()) {
                    (Some(c), None) => Command::Flip(c),
                    _ => Command::Flip('?'),
                }
            }
            "go" => {
                self.arity(4)?;
                let c = |i| {
                    let v = self.int(i, "coordinate")?;
                    i16::try_from(v).map_err(|_| {
                        self.out_of_range("coordinate", v.to_string(), "-500..=500 cm")
                    })
                };
                let speed = self.small(self.int(3, "speed")?, "speed", "10..=100 cm/s")?;
                Command::Go([c(0)?, c(1)?, c(2)?], u8::try_from(speed).unwrap_or(u8::MAX))
            }
            "speed" => {
                self.arity(1)?;
                let s = self.small(self.int(0, "speed")?, "speed", "10..=100 cm/s")?;
                Command::Speed(u8::try_from(s).unwrap_or(u8::MAX))
            }
            "rc" => {
                self.arity(4)?;
                let mut rc = [0i8; 4];
                for (i, c) in rc.iter_mut().enumerate() {
                    let v = self.int(i, "channel")?;
                    *c = i8::try_from(v.clamp(-128, 127)).unwrap_or(0);
                    if !(-100..=100).contains(&v) {
                        return Err(self.out_of_range(
                            "channel",
                            v.to_string(),
                            "-100..=100 percent",
                        ));
                    }
                }
                Command::Rc(rc)
            }
            _ => return Ok(None),
        };
        Ok(Some(cmd))
    }

    /// The network and video settings (wifi, ap, port, setfps, setbitrate, setresolution);
    /// None for another word.
    fn setting(&self) -> Result<Option<Command>, CommandError> {
        let (word, args) = (self.word, &self.args);
        let cmd = match word {
            "wifi" | "ap" => {
                self.arity(2)?;
                let (s, p) = (args[0].to_owned(), args[1].to_owned());
                if word == "ap" { Command::Ap(s, p) } else { Command::Wifi(s, p) }
            }
            "port" => {
                self.arity(2)?;
                let p = |i| self.small(self.int(i, "port")?, "port", "1..=65535");
                Command::Port(p(0)?, p(1)?)
            }
            "setfps" => {
                self.arity(1)?;
                Command::SetFps(match args[0] {
                    "low" => Fps::Low,
                    "middle" => Fps::Middle,
                    "high" => Fps::High,
                    other => {
                        return Err(self.out_of_range(
                            "rate",
                            other.to_owned(),
                            "low, middle or high",
                        ));
                    }
                })
            }
            "setbitrate" => {
                self.arity(1)?;
                let b = self.small(self.int(0, "bitrate")?, "bitrate", "0..=5")?;
                Command::SetBitrate(u8::try_from(b).unwrap_or(u8::MAX))
            }
            "setresolution" => {
                self.arity(1)?;
                match args[0] {
                    "low" => Command::SetResolution { high: false },
                    "high" => Command::SetResolution { high: true },
                    other => {
                        return Err(self.out_of_range(
                            "resolution",
                            other.to_owned(),
                            "low or high",
                        ));
                    }
                }
            }
            _ => return Ok(None),
        };
        Ok(Some(cmd))
    }

    /// A read command (`battery?`, …) or a move in one direction; any other word is unknown.
    fn read_or_move(&self) -> Result<Command, CommandError> {
        let word = self.word;
        if let Some((q, _)) = QUERIES.iter().find(|(_, w)| *w == word) {
            self.arity(0)?;
            Ok(Command::Read(*q))
        } else if let Some((d, _)) = DIRECTIONS.iter().find(|(_, w)| *w == word) {
            self.arity(1)?;
            Ok(Command::Move(*d, self.small(self.int(0, "distance")?, "distance", "20..=500 cm")?))
        } else {
            Err(CommandError::Unknown(word.to_owned()))
        }
    }
}

/// A drone's reply to a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// `ok`.
    Ok,
    /// `error` or `error <reason>` (the reason, possibly empty). Older firmware also answers
    /// `out of range` and `unknown command: …`; those are errors too.
    Error(String),
    /// Anything else: the value of a read command (`87`, `SDK 3.0`, …).
    Value(String),
}

/// Longest reply accepted (a serial number or an SSID is a few dozen bytes).
pub const MAX_REPLY_LEN: usize = 256;

impl Reply {
    /// Reads a reply datagram: UTF-8 text, surrounding whitespace removed.
    ///
    /// # Errors
    /// A description when it is empty, not UTF-8, too long or holds control characters.
    pub fn parse(datagram: &[u8]) -> Result<Reply, &'static str> {
        if datagram.len() > MAX_REPLY_LEN {
            return Err("oversized");
        }
        let text = std::str::from_utf8(datagram).map_err(|_| "not_utf8")?.trim();
        if text.is_empty() {
            return Err("empty");
        }
        if text.chars().any(char::is_control) {
            return Err("control_characters");
        }
        let lower = text.to_ascii_lowercase();
        Ok(if lower == "ok" {
            Reply::Ok
        } else if let Some(reason) = lower.strip_prefix("error") {
            Reply::Error(text[text.len() - reason.len()..].trim().to_owned())
        } else if lower == "out of range" || lower.starts_with("unknown command") {
            Reply::Error(text.to_owned())
        } else {
            Reply::Value(text.to_owned())
        })
    }

    /// Whether this reply is the kind `answer` expects (a value to a read, ok/error to the rest).
    pub fn fits(&self, answer: Answer) -> bool {
        match (self, answer) {
            (_, Answer::None) => false,
            (Reply::Error(_), _) => true,
            (Reply::Ok, Answer::OkOrError) => true,
            (Reply::Value(_), Answer::Value) => true,
            _ => false,
        }
    }
}

impl fmt::Display for Reply {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reply::Ok => f.write_str("ok"),
            Reply::Error(r) if r.is_empty() => f.write_str("error"),
            Reply::Error(r) => write!(f, "error {r}"),
            Reply::Value(v) => f.write_str(v),
        }
    }
}

#[cfg(test)]
#[path = "command_tests.rs"]
mod tests;
