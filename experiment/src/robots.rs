//! `[[robots]]`: each robot's name, where it starts, its place in the formation, and which
//! program is its agent.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One `[[robots]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Robot name (a key segment: letters, digits, `-`, `_`; not one of
    /// [`RESERVED_ROBOT_NAMES`](super::RESERVED_ROBOT_NAMES)).
    pub name: String,
    /// Initial position, robot minus landmark, world W, m.
    pub position: [f64; 3],
    /// Initial yaw, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Formation offset p*_i, world x-y, m.
    pub offset: [f64; 2],
    /// With `[tello] virtual = false`: the drone's address, `HOST[:PORT]` (port 8889 when left
    /// out), e.g. "192.168.10.11" on an access point (docs/hardware.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tello: Option<String>,
    /// With `[tello] virtual = false`, direct mode: the network interface this drone's Wi-Fi is
    /// on, e.g. "wlan1" — its command, state and video sockets are bound to it
    /// (SO_BINDTODEVICE), so that drones that all answer at 192.168.10.1, one adapter each,
    /// are flown as the drones they are. Needs root (CAP_NET_RAW).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interface: Option<String>,
    /// Which program is this robot's agent (docs/wire.md, "Writing an agent").
    #[serde(default, skip_serializing_if = "AgentProgram::is_builtin")]
    pub agent: AgentProgram,
}

/// `[[robots]] agent`: the program that is a robot's brain. Whatever it is, it meets the same
/// contract on the bus, and the simulator and the other agents cannot tell one from another.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum AgentProgram {
    /// `"builtin"`: `advswarm agent`, started by the launcher (the default).
    #[default]
    Builtin,
    /// `{ command = ["path", "arg", …] }`: a program the launcher starts with the arguments a
    /// built-in agent gets after `command`'s own (`--robot R --config FILE --seed S --run-id N
    /// --out DIR --connect EP… [--credentials DIR]`), supervised like a built-in agent. A
    /// relative program path is taken from the directory the launcher runs in; a bare name is
    /// looked up on `PATH`.
    Command(Vec<String>),
    /// `"external"`: started by someone else; the launcher prints and writes to `run.json`
    /// what it needs to join, then waits `[agent] external_wait_s` for its liveliness token.
    External,
}

impl AgentProgram {
    /// Whether this is the built-in agent.
    pub fn is_builtin(&self) -> bool {
        matches!(self, AgentProgram::Builtin)
    }

    /// How the config names it: `builtin`, `external`, or the command line.
    pub fn describe(&self) -> String {
        match self {
            AgentProgram::Builtin => "builtin".into(),
            AgentProgram::External => "external".into(),
            AgentProgram::Command(argv) => format!("command {argv:?}"),
        }
    }
}

/// What the TOML may hold: a name or a table with the command.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Written {
    Name(String),
    Table(CommandTable),
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CommandTable {
    command: Vec<String>,
}

impl Serialize for AgentProgram {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AgentProgram::Builtin => Written::Name("builtin".into()),
            AgentProgram::External => Written::Name("external".into()),
            AgentProgram::Command(command) => {
                Written::Table(CommandTable { command: command.clone() })
            }
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for AgentProgram {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let expected = "\"builtin\", \"external\" or { command = [\"program\", \"arg\", …] }";
        let written = Written::deserialize(d)
            .map_err(|_| serde::de::Error::custom(format!("agent: expected {expected}")))?;
        match written {
            Written::Name(n) if n == "builtin" => Ok(AgentProgram::Builtin),
            Written::Name(n) if n == "external" => Ok(AgentProgram::External),
            Written::Name(n) => {
                Err(serde::de::Error::custom(format!("agent = {n:?}: expected {expected}")))
            }
            Written::Table(t) => Ok(AgentProgram::Command(t.command)),
        }
    }
}
