//! `[network]` and `[network.comm]`: how each process reaches the others over Zenoh, and the
//! robots' own communication network when it is a separate one.

use serde::{Deserialize, Serialize};

/// The Zenoh mode of a node's session (the launcher alone is a router).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum NetworkMode {
    /// Every message goes through a router.
    #[default]
    Client,
    /// Direct links between processes, found by gossip through the router.
    Peer,
}

impl NetworkMode {
    /// The name used in configs, on the command line and in Zenoh's configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            NetworkMode::Client => "client",
            NetworkMode::Peer => "peer",
        }
    }
}

impl std::fmt::Display for NetworkMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `[network]`: how each process reaches the others over Zenoh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkSection {
    /// Endpoint the launcher listens on as the Zenoh router; port 0 = a free port.
    pub listen: String,
    /// Endpoints the sim and agents connect to; empty = the launcher's listen endpoint.
    pub connect: Vec<String>,
    /// Zenoh mode of the sim, agent and attacker processes: `client` (every message through the
    /// launcher's router) or `peer` (direct links between processes, found by gossip through the
    /// router: one hop instead of two).
    pub mode: NetworkMode,
    /// A Zenoh JSON5 configuration file (Zenoh's own format) for the sim, agent and attacker
    /// sessions, used instead of the settings above (`connect` and `mode` still override it when
    /// given); a relative path is relative to the working directory.
    pub zenoh_config: Option<String>,
    /// Zenoh link lease, ms: how soon a silently lost link (and with it a neighbour's liveliness
    /// token) is noticed, 100 to 86 400 000 (a day). Zenoh's default is 10 000.
    pub lease_ms: Option<u64>,
    /// Whether messages of 3 KB and more — camera frames — go through shared memory to a
    /// session on the same host instead of its socket (Zenoh's transport optimisation: one copy
    /// into a POSIX shared-memory pool of 16 MB a session, a descriptor on the link, the
    /// receiver reading the pixels in place). Sessions on other hosts, or a pool that is full,
    /// get the bytes over the link as before. Default true; false where /dev/shm is small (a
    /// container's 64 MB) or to measure the difference (BENCHMARKS.md).
    pub shared_memory: bool,
    /// The robots' communication network, when it is not the one above: the agents publish
    /// and receive `state` and liveliness there, while sensor data, commands and the clock stay
    /// on the main session (they stand in for a robot's onboard links).
    pub comm: Option<CommSection>,
    /// `[network.links]`: the medium between robots (loss, delay, rate limit, range of each
    /// directed link, on a schedule); absent = every message arrives at once.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub links: Option<crate::links::LinksSection>,
}

impl Default for NetworkSection {
    fn default() -> Self {
        Self {
            listen: "tcp/127.0.0.1:0".into(),
            connect: Vec::new(),
            mode: NetworkMode::Client,
            zenoh_config: None,
            lease_ms: None,
            shared_memory: true,
            comm: None,
            links: None,
        }
    }
}

/// `[network.comm]`: the agents' second Zenoh session, for robot-to-robot traffic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommSection {
    /// `client` or `peer` (default client).
    pub mode: Option<NetworkMode>,
    /// Endpoints (a router of the communication network).
    pub connect: Vec<String>,
    /// Endpoints to listen on (peer mode).
    pub listen: Vec<String>,
    /// A Zenoh JSON5 configuration file for this session instead of the settings above.
    pub zenoh_config: Option<String>,
}
