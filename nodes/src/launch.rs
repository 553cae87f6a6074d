//! How a node process is launched ([`NodeArgs`]: the experiment, the run, the bus and the
//! identity every node subcommand takes) and how it ends ([`and_stats`]).

use advswarm_bus::SessionSpec;
use advswarm_bus::security::Identity;
use advswarm_experiment::role::Role;
use advswarm_experiment::{Experiment, NetworkMode};
use std::path::PathBuf;

/// Arguments shared by the node subcommands.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// Experiment file (TOML), the same one every process of the run reads.
    #[arg(long)]
    pub config: PathBuf,
    /// Seed, overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// The run's nonce (`advswarm run` draws one per run): every message this process sends
    /// carries it, and messages of any other run are refused and counted (`other_run`).
    /// Processes started by hand across hosts give them all the same value (default 0).
    #[arg(long, default_value_t = 0)]
    pub run_id: u64,
    /// Directory for this process's log files.
    #[arg(long)]
    pub out: PathBuf,
    /// Zenoh endpoint to connect to (repeatable), overriding `network.connect`.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable; peer mode).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh mode, overriding `network.mode`.
    #[arg(long, value_enum)]
    pub mode: Option<NetworkMode>,
    /// A Zenoh JSON5 configuration file for this process's session, overriding
    /// `network.zenoh_config` (`--mode`, `--connect` and `--listen` still override it).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Agents: endpoint of the robots' communication network (repeatable), overriding
    /// `network.comm.connect`; given, states and liveliness go over a second session.
    #[arg(long)]
    pub comm_connect: Vec<String>,
    /// Agents: a Zenoh JSON5 file for the communication-network session.
    #[arg(long)]
    pub comm_zenoh_config: Option<PathBuf>,
    /// With `[security]`: the credentials directory (`advswarm keys init`; `advswarm run` makes
    /// one per run), overriding `security.credentials`. This process reads its own role's.
    #[arg(long)]
    pub credentials: Option<PathBuf>,
    /// With `[tello]`: a robot's Tello address, ROBOT=HOST[:PORT] (repeatable), overriding
    /// `robots[i].tello`; the simulator binds its virtual Tellos there, the agent flies it.
    #[arg(long)]
    pub tello: Vec<String>,
}

impl NodeArgs {
    /// The main session of a process in `role`: flags over `[network]`, and with `[security]`
    /// the role's credentials.
    pub fn session_spec(&self, exp: &Experiment, role: Role) -> anyhow::Result<SessionSpec> {
        let n = &exp.network;
        let file = self.zenoh_config.clone().or_else(|| n.zenoh_config.as_ref().map(PathBuf::from));
        let mode = self.mode.or_else(|| file.is_none().then_some(n.mode));
        Ok(SessionSpec {
            connect: if self.connect.is_empty() { n.connect.clone() } else { self.connect.clone() },
            listen: self.listen.clone(),
            lease_ms: n.lease_ms,
            mode: mode.map(Into::into),
            zenoh_config: file,
            identity: self.identity(exp, role)?,
            shared_memory: Some(n.shared_memory),
        })
    }

    /// Who this process is on a secure bus: `[security] mode` and the credentials directory
    /// (`--credentials`, else `security.credentials`); None without `[security]`.
    pub fn identity(&self, exp: &Experiment, role: Role) -> anyhow::Result<Option<Identity>> {
        let mode = exp.security.mode;
        if !mode.is_secure() {
            return Ok(None);
        }
        let dir = self
            .credentials
            .clone()
            .or_else(|| exp.security.credentials.as_ref().map(PathBuf::from))
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "[security] mode = {mode:?} and no credentials for role {role}: give --credentials DIR or security.credentials (advswarm keys init makes them)",
                    mode = mode.as_str()
                )
            })?;
        Ok(Some(Identity { mode, dir, role, swarm: exp.swarm().as_str().to_owned() }))
    }

    /// The robots' communication-network session of agent `role`, when it is a separate one.
    pub fn comm_spec(&self, exp: &Experiment, role: Role) -> anyhow::Result<Option<SessionSpec>> {
        let c = exp.network.comm.clone().unwrap_or_default();
        let file =
            self.comm_zenoh_config.clone().or_else(|| c.zenoh_config.as_ref().map(PathBuf::from));
        let connect =
            if self.comm_connect.is_empty() { c.connect } else { self.comm_connect.clone() };
        if exp.network.comm.is_none() && file.is_none() && connect.is_empty() {
            return Ok(None);
        }
        Ok(Some(SessionSpec {
            mode: c.mode.or_else(|| file.is_none().then_some(NetworkMode::Client)).map(Into::into),
            connect,
            listen: c.listen,
            lease_ms: exp.network.lease_ms,
            zenoh_config: file,
            identity: self.identity(exp, role)?,
            shared_memory: Some(exp.network.shared_memory),
        }))
    }

    /// Robot i's Tello address: `--tello`, else `robots[i].tello`.
    pub fn tello_address(
        &self,
        exp: &Experiment,
        i: usize,
    ) -> anyhow::Result<std::net::SocketAddr> {
        let name = &exp.robots[i].name;
        let flags = advswarm_experiment::tello::parse_assignments(&self.tello)?;
        if let Some((_, a)) = flags.iter().find(|(n, _)| n == name) {
            return Ok(*a);
        }
        match &exp.robots[i].tello {
            Some(a) => advswarm_experiment::tello::parse_address(a),
            None => anyhow::bail!(
                "robot {name:?} has no Tello address: give --tello {name}=HOST[:PORT] or robots[{i}].tello (advswarm run assigns virtual ones)"
            ),
        }
    }

    /// The run's seed: the flag, else the config's.
    pub fn seed(&self, exp: &Experiment) -> u64 {
        self.seed.unwrap_or(exp.experiment.seed)
    }

    /// The experiment file, validated, planned with the run's seed (a jittered lockstep clock
    /// is drawn from it, and every process of the run must draw the same).
    pub fn experiment(&self) -> anyhow::Result<Experiment> {
        let exp = Experiment::load(&self.config)?;
        let seed = self.seed(&exp);
        Ok(exp.with_seed(seed))
    }
}

/// A node's result once it has tried to write its stats file: the loop's own error comes first
/// (a full disk usually fails a log row before the stats file, and that error names what filled
/// up), a stats error after it is logged beside it; after a clean loop the stats error is the
/// result. `process` names the node in the logged line, as `main.rs` does in the result.
pub fn and_stats(
    process: &str,
    result: anyhow::Result<()>,
    stats: anyhow::Result<()>,
) -> anyhow::Result<()> {
    match (result, stats) {
        (Err(e), Err(s)) => {
            tracing::error!("{process}: {s:#}");
            Err(e)
        }
        (result, stats) => result.and(stats),
    }
}
