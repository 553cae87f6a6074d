//! The run directory: every file and folder a run writes, named in one place.
//!
//! A run directory is shared by processes that never talk about files to each other: the
//! launcher copies the config and joins the logs, the simulator, the attacker and every agent
//! write their own CSV and stats file into it, `advswarm report` gathers what hosts copied into
//! it, and `reproduce` and `compare-attacks` read finished runs back. Each of them asks a
//! [`RunDir`] for a path instead of spelling the name, so a name changes here or nowhere; the
//! readers of the typed files ([`crate::stats`], [`crate::summary::Summary`]) are here too, so
//! that every error names the file it came from.
//!
//! ```text
//! <run>/config.toml                   the experiment file the processes ran with (a copy)
//! <run>/processes.json                which pid is which
//! <run>/logs/<process>.log            each process's stdout and stderr
//! <run>/truth.csv                     the simulator's ground truth
//! <run>/agent-<robot>.csv             one agent's log rows
//! <run>/attack-<robot>.csv            the attacker's detection-level log of a target
//! <run>/image-attack-<robot>.csv      the attacker's camera log of a target
//! <run>/<process>.stats.json          sim, attacker, agent-<robot>: counters at exit
//! <run>/log.csv                       the joined log (launcher)
//! <run>/run.mcap, recorder.stats.json  with `--record`: every sample of the run (launcher)
//! <run>/summary.json, report.md, plots/   the report
//! ```
//!
//! Batches of runs (`reproduce`, `compare-attacks`) keep one run directory per config and seed
//! under `<out>/runs/<name>/seed-<S>/` ([`seed_run`]).
//!
//! Every file above but the per-tick CSVs (`runlog::RowWriter`) and the process logs is written
//! whole and atomically ([`crate::atomic`]), so a reader never finds half a stats file.

use crate::Experiment;
use crate::atomic::write_atomic;
use crate::role::{ATTACKER, COORDINATOR, SIM, agent_process};
use crate::stats::{AgentStats, AttackerStats, SimStats};
use crate::summary::Summary;
use anyhow::Context;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// `<out>/runs/<name>`: the runs of one config in a batch (`reproduce`, `compare-attacks`).
pub fn runs_of(out: &Path, name: &str) -> PathBuf {
    out.join("runs").join(name)
}

/// `<out>/runs/<name>/seed-<seed>`: one run of a batch.
pub fn seed_run(out: &Path, name: &str, seed: u64) -> RunDir {
    RunDir::new(runs_of(out, name).join(format!("seed-{seed}")))
}

/// One run's output directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run directory at `root` (nothing is created).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `config.toml`: the launcher's copy of the experiment file, which every process reads.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }

    /// `log.csv`: every agent's rows joined, truth filled in, sorted by tick and robot.
    pub fn log_csv(&self) -> PathBuf {
        self.root.join("log.csv")
    }

    /// `graph.csv`: per tick, the graph of σ(t) and the graph that delivered, with their
    /// measures (`runlog::GraphRow`).
    pub fn graph_csv(&self) -> PathBuf {
        self.root.join("graph.csv")
    }

    /// `reconvergence.csv`: how long the formation took to converge after each switch and
    /// fault (`runlog::Reconvergence`).
    pub fn reconvergence_csv(&self) -> PathBuf {
        self.root.join("reconvergence.csv")
    }

    /// `truth.csv`: the simulator's ground truth, one row per robot per tick.
    pub fn truth_csv(&self) -> PathBuf {
        self.root.join("truth.csv")
    }

    /// `summary.json`: the run's [`Summary`].
    pub fn summary_json(&self) -> PathBuf {
        self.root.join("summary.json")
    }

    /// `report.md`: the Markdown report.
    pub fn report_md(&self) -> PathBuf {
        self.root.join("report.md")
    }

    /// `plots/`: the report's figures, `<name>.png` and `<name>.svg`.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }

    /// `logs/`: the processes' stdout and stderr.
    pub fn logs(&self) -> PathBuf {
        self.root.join("logs")
    }

    /// `logs/<process>.log`: one process's stdout and stderr (appended to).
    pub fn process_log(&self, process: &str) -> PathBuf {
        self.logs().join(format!("{process}.log"))
    }

    /// `processes.json`: name, pid and exit status of every process the launcher started
    /// (written when they have started, and again when the lab restarts a router: its new pid).
    pub fn processes_json(&self) -> PathBuf {
        self.root.join("processes.json")
    }

    /// `credentials/`: the credentials `advswarm run` makes for a run on a secure bus without
    /// `security.credentials` (src/security/credentials.rs has the layout).
    pub fn credentials(&self) -> PathBuf {
        self.root.join("credentials")
    }

    /// `run.json`: the run's identity ([`crate::stats::RunIdentity`]: its nonce and seed),
    /// written before any process starts, for whoever joins the run from outside.
    pub fn run_json(&self) -> PathBuf {
        self.root.join("run.json")
    }

    /// `run.mcap`: with `run --record`, every sample of the run (`crate::record`).
    pub fn mcap(&self) -> PathBuf {
        self.root.join("run.mcap")
    }

    /// `recorder.stats.json`: what `run.mcap` holds (`crate::record::RecordStats`).
    pub fn recorder_stats(&self) -> PathBuf {
        self.stats_file("recorder")
    }

    /// `agent-<robot>.csv`: one agent's log rows (`runlog::LogRow`).
    pub fn agent_csv(&self, robot: &str) -> PathBuf {
        self.root.join(format!("{}.csv", agent_process(robot)))
    }

    /// `agent-<robot>.stats.json`: one agent's [`AgentStats`].
    pub fn agent_stats(&self, robot: &str) -> PathBuf {
        self.stats_file(&agent_process(robot))
    }

    /// `bus-<robot>.csv`: the rows the launcher logged of a robot whose agent is another
    /// program, from what it published (`runlog::LogRow`); it becomes `agent-<robot>.csv` when
    /// the program left none of its own.
    pub fn bus_csv(&self, robot: &str) -> PathBuf {
        self.root.join(format!("bus-{robot}.csv"))
    }

    /// `bus-<robot>.stats.json`: what the launcher saw of such an agent's messages
    /// ([`crate::stats::ContractStats`]).
    pub fn bus_stats(&self, robot: &str) -> PathBuf {
        self.root.join(format!("bus-{robot}.stats.json"))
    }

    /// `sim.stats.json`: the simulator's [`SimStats`].
    pub fn sim_stats(&self) -> PathBuf {
        self.stats_file(SIM)
    }

    /// `coordinator.stats.json`: a flight's `CoordinatorStats` (the run clock's UNIX origin).
    pub fn coordinator_stats(&self) -> PathBuf {
        self.stats_file(COORDINATOR)
    }

    /// `preflight.json`: every drone's preflight of a flight, as the coordinator heard them
    /// (`advswarm fly` prints it).
    pub fn preflight_json(&self) -> PathBuf {
        self.root().join("preflight.json")
    }

    /// `attacker.stats.json`: the attacker's [`AttackerStats`].
    pub fn attacker_stats(&self) -> PathBuf {
        self.stats_file(ATTACKER)
    }

    /// `attack-<robot>.csv`: what the attacker did to a target's detections (`runlog::AttackRow`).
    pub fn attack_csv(&self, robot: &str) -> PathBuf {
        self.root.join(format!("attack-{robot}.csv"))
    }

    /// `image-attack-<robot>.csv`: what the attacker did to a target's camera frames
    /// (`node::attacker::ImageAttackRow`).
    pub fn image_attack_csv(&self, robot: &str) -> PathBuf {
        self.root.join(format!("image-attack-{robot}.csv"))
    }

    /// `<process>.stats.json`.
    fn stats_file(&self, process: &str) -> PathBuf {
        self.root.join(format!("{process}.stats.json"))
    }

    /// The experiment the run ran (its `config.toml`).
    pub fn experiment(&self) -> anyhow::Result<Experiment> {
        Experiment::load(&self.config())
    }

    /// Reads `summary.json`.
    pub fn read_summary(&self) -> anyhow::Result<Summary> {
        read_json(&self.summary_json())
    }

    /// Reads `agent-<robot>.stats.json`.
    pub fn read_agent_stats(&self, robot: &str) -> anyhow::Result<AgentStats> {
        read_json(&self.agent_stats(robot))
    }

    /// Reads `sim.stats.json`.
    pub fn read_sim_stats(&self) -> anyhow::Result<SimStats> {
        read_json(&self.sim_stats())
    }

    /// Reads `attacker.stats.json`.
    pub fn read_attacker_stats(&self) -> anyhow::Result<AttackerStats> {
        read_json(&self.attacker_stats())
    }
}

/// Reads a JSON file as `T`; the error names the file (missing, unreadable, or not a `T`).
pub fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        let kind = std::any::type_name::<T>().rsplit("::").next().unwrap_or("file");
        format!("{} is not a valid {kind}", path.display())
    })
}

/// Writes `value` as pretty JSON, atomically ([`write_atomic`]: a full disk leaves the old file
/// or none, never a truncated one); the error names the file and keeps the OS error.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> anyhow::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value)
        .with_context(|| format!("cannot serialise {}", path.display()))?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::AgentStats;

    fn name(p: &Path) -> &str {
        p.file_name().and_then(|n| n.to_str()).unwrap()
    }

    #[test]
    fn names_are_the_files_a_run_writes() {
        let dir = tempfile::TempDir::new().unwrap();
        let run = RunDir::new(dir.path());
        assert_eq!(run.root(), dir.path());
        for (path, expected) in [
            (run.config(), "config.toml"),
            (run.log_csv(), "log.csv"),
            (run.truth_csv(), "truth.csv"),
            (run.summary_json(), "summary.json"),
            (run.report_md(), "report.md"),
            (run.plots(), "plots"),
            (run.logs(), "logs"),
            (run.processes_json(), "processes.json"),
            (run.agent_csv("r2"), "agent-r2.csv"),
            (run.agent_stats("r2"), "agent-r2.stats.json"),
            (run.sim_stats(), "sim.stats.json"),
            (run.attacker_stats(), "attacker.stats.json"),
            (run.attack_csv("r2"), "attack-r2.csv"),
            (run.image_attack_csv("r2"), "image-attack-r2.csv"),
        ] {
            assert_eq!(path.parent(), Some(dir.path()), "{expected}");
            assert_eq!(name(&path), expected);
        }
        assert_eq!(run.process_log("agent-r2"), dir.path().join("logs/agent-r2.log"));
        assert_eq!(crate::role::agent_robot(&agent_process("r2")), Some("r2"));
        assert_eq!(crate::role::agent_robot(SIM), None);
        let batch = seed_run(Path::new("out/reproduce"), "exp03", 2);
        assert_eq!(batch.root(), Path::new("out/reproduce/runs/exp03/seed-2"));
    }

    #[test]
    fn the_report_reads_what_the_writers_write_there() {
        let dir = tempfile::TempDir::new().unwrap();
        let run = RunDir::new(dir.path());
        let stats = AgentStats { robot: "r2".into(), ticks: 5, ..AgentStats::default() };
        write_json(&run.agent_stats("r2"), &stats).unwrap();
        assert_eq!(run.read_agent_stats("r2").unwrap(), stats);

        // Missing or malformed: an error naming the file, never a default.
        let err = format!("{:#}", run.read_sim_stats().unwrap_err());
        assert!(err.contains("sim.stats.json"), "{err}");
        std::fs::write(run.attacker_stats(), "{\"messages\": \"many\"}").unwrap();
        let err = format!("{:#}", run.read_attacker_stats().unwrap_err());
        assert!(err.contains("attacker.stats.json") && err.contains("AttackerStats"), "{err}");
    }

    #[test]
    fn a_full_disk_is_an_error_naming_the_file() {
        let full = Path::new("/dev/full");
        if !full.exists() {
            eprintln!("skipped: no /dev/full");
            return;
        }
        let err = format!("{:#}", write_json(full, &AgentStats::default()).unwrap_err());
        assert!(err.contains("cannot write /dev/full: No space left on device"), "{err}");
    }
}
