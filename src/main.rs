//! `advswarm`: the launcher and lab of the advswarm system.
//!
//! Subcommands: `reproduce` regenerates the paper's tables; `predict` gives an attack schedule's
//! expected cost to the estimator from the Riccati recursion alone; `run` runs an experiment end to end (launcher + Zenoh router, simulator and one
//! agent process per robot); `sim` and `agent` are those processes; `replay` runs the estimator
//! over a recorded trace (JSON lines); `router` is a Zenoh router for deployments across hosts;
//! `netlab` and `delay-proxy` build network-namespace labs (`advswarm_lab::netlab`); `virtual-tello` answers
//! the Tello SDK over UDP as one or several simulated drones (`advswarm_nodes::tello::cli`).

// The doc comments here are the command line's help, not documentation: `[attack]` and
// `<robot>` are what a user types.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use advswarm_bus::{router, security};
use advswarm_lab::{
    compare, compare_defences, netlab, perception, predict, record, replay, reproduce, run, sweep,
    view,
};
use advswarm_nodes as node;
use advswarm_nodes::tello::cli as tello;
use anyhow::Context;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

/// Perception-based multi-robot coordination under adversarial perception.
#[derive(Debug, Parser)]
#[command(name = "advswarm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run localization + gating + Kalman filter + observability over a recorded trace and print
    /// one JSON object per input line (format: README, "Replay a trace").
    Replay(replay::ReplayArgs),
    /// Record every sample on the swarm's keys into an MCAP file (one channel per key, the CBOR
    /// payloads verbatim, each message type's CDDL as its schema; docs/recording.md)
    Record(record::RecordArgs),
    /// Serve a live run to the Foxglove app over its WebSocket protocol: images, boxes, the 3D
    /// scene and the filter's series (docs/recording.md)
    View(view::ViewArgs),
    /// Put a recording back on the bus: timed (--rate, --max) or in lockstep into fresh agents
    /// (--lockstep; `advswarm run CONFIG --play FILE` launches them)
    Play(advswarm_nodes::play::PlayArgs),
    /// Run an experiment: the simulator and one agent process per robot over Zenoh, then the
    /// report (log.csv, summary.json, report.md, plots/) in the output directory.
    Run(run::RunArgs),
    /// Regenerate the paper's Tables I-III: every configs/paper/expNN.toml for several seeds,
    /// then tables.md, tables.csv and a Fig. 5a/5b-style figure.
    Reproduce(reproduce::ReproduceArgs),
    /// The expected sup and Σ of ‖P_k‖₂ of an experiment's attacked robot from the Kalman
    /// filter's Riccati recursion alone: a Monte Carlo over the attack schedule, no simulation.
    Predict(predict::PredictArgs),
    /// Image-level attacks on the learned detector beside detection-level attacks of the same
    /// strength (configs/attacks/): out/attacks/attacks.md and attacks.csv.
    CompareAttacks(compare::CompareArgs),
    /// Every attack of configs/defences/compare/ against every defence (none, the monitors, the
    /// sight check, W-MSR, all): out/defences/defences.md and defences.csv.
    CompareDefences(compare_defences::CompareDefencesArgs),
    /// A parameter grid: every combination of the `--set PATH=V1,V2,…` values × seeds, one run
    /// each; out/sweep/sweep.csv, sweep.md and plots/sweep.png.
    Sweep(sweep::SweepArgs),
    /// Join the logs of a run started by hand (across hosts) and write its report.
    Report(run::ReportArgs),
    /// A Zenoh router for deployments across hosts (docs/deploy.md).
    Router(router::RouterArgs),
    /// Credentials for a secure bus: `init` makes a CA and every role's certificate, key and
    /// password with the router's access-control rules; `check` tells whether they are valid.
    Keys(security::cli::KeysArgs),
    /// Fly the formation on real Tellos (`[tello] virtual = false`): agents on the drones'
    /// video, a coordinator for the clock and the graph, the report from the logs.
    Fly(run::fly::FlyArgs),
    /// The simulator process of a run (started by `advswarm run`).
    Sim(node::launch::NodeArgs),
    /// The coordinator of a flight: the run's clock and σ(t) (started by `advswarm fly`).
    Coordinator(node::coordinator::CoordinatorArgs),
    /// The attacker process of a run with an [attack] section (started by `advswarm run`).
    Attacker(node::launch::NodeArgs),
    /// Forward TCP connections with a fixed delay plus jitter (the network lab's links).
    DelayProxy(netlab::cli::DelayProxyArgs),
    /// Network lab (root): `up SPEC.toml` builds namespaces for routers and robots, `down`
    /// removes one, `cleanup` removes those whose owner died.
    Netlab(netlab::cli::NetlabArgs),
    /// One or several virtual Tello EDUs answering the SDK over UDP, in a world of their own,
    /// for any Tello client.
    VirtualTello(tello::VirtualTelloArgs),
    /// Send SDK commands to one Tello through the driver (acknowledged, with typed errors) and
    /// print its replies and state: `advswarm tello --drone 192.168.10.1 battery? takeoff land`.
    Tello(tello::TelloArgs),
    /// Render a detector's training or held-out set with the simulator's renderer (YOLO layout:
    /// images/, labels/, labels.jsonl, dataset.json).
    RenderDataset(perception::dataset::RenderDatasetArgs),
    /// Score the detector on a held-out set rendered in memory by each engine: AP@0.5 per class
    /// and the jackal's width error, as training/evaluate.py does, through the agent's own
    /// detector.
    EvaluateDetector(perception::evaluate::EvaluateDetectorArgs),
    /// One robot's agent process of a run (started by `advswarm run`), or several robots'
    /// (`[agent] robots_per_process`).
    Agent {
        /// The robot this agent flies (a name from the experiment's [[robots]]); repeated, the
        /// process hosts each robot's agent.
        #[arg(long, required = true)]
        robot: Vec<String>,
        #[command(flatten)]
        node: node::launch::NodeArgs,
    },
}

/// Runs a node's async main on a small runtime and maps its result to an exit status. Its error
/// is prefixed by `process`, the node's process name (`sim`, `attacker`, `agent-<robot>`), so
/// that the launcher, which shows a dead child's last log lines, and whoever reads the log
/// know which process failed: `agent-r2: cannot write out/agent-r2.csv: No space left …`.
fn run_node(
    process: &str,
    fut: impl Future<Output = anyhow::Result<()>>,
) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
        .with_context(|| process.to_owned())?;
    runtime.block_on(fut).with_context(|| process.to_owned())?;
    Ok(ExitCode::SUCCESS)
}

/// Whether this process will open Zenoh sessions over TLS (`[security] mode = "tls"`), which
/// needs Zenoh's runtimes on one thread ([`security::TLS_ZENOH_RUNTIME`]).
fn wants_tls(command: &Command) -> bool {
    let config = match command {
        Command::Run(a) => &a.config,
        Command::Record(a) => match &a.bus.config {
            Some(c) => c,
            None => return false,
        },
        Command::Fly(a) => &a.config,
        Command::Sim(a) | Command::Attacker(a) => &a.config,
        Command::Agent { node, .. } => &node.config,
        Command::Coordinator(a) => &a.node.config,
        Command::Router(a) => {
            return a.security == Some(advswarm_experiment::security::SecurityMode::Tls);
        }
        // The batches launch their runs in this process: each run's router session with them.
        Command::Reproduce(a) => return a.wants_tls(),
        Command::CompareAttacks(a) => return a.wants_tls(),
        Command::CompareDefences(a) => return a.wants_tls(),
        Command::Sweep(a) => &a.config,
        _ => return false,
    };
    security::file_wants_tls(config)
}

fn main() -> ExitCode {
    // The launcher's children are this very binary, whatever its file is named.
    run::running_as_advswarm();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    if wants_tls(&cli.command) {
        // SAFETY: no thread has been started yet (tracing's subscriber and clap start none).
        unsafe { security::serialize_zenoh_for_tls() };
    }
    let result = match cli.command {
        Command::Replay(args) => replay::run(&args),
        Command::Record(args) => run_node("recorder", record::run(&args)),
        Command::Play(args) => run_node("player", advswarm_nodes::play::run(&args)),
        Command::View(args) => run_node("viewer", view::run(&args)),
        // The commands that write files name themselves in their errors, as the nodes do.
        Command::Run(args) => run::run(&args).context("launcher"),
        Command::Reproduce(args) => reproduce::run(&args).context("reproduce"),
        Command::Predict(args) => predict::run(&args).context("predict"),
        Command::CompareAttacks(args) => compare::run(&args).context("compare-attacks"),
        Command::CompareDefences(args) => compare_defences::run(&args).context("compare-defences"),
        Command::Sweep(args) => sweep::run(&args).context("sweep"),
        Command::Router(args) => router::run(&args),
        Command::Keys(args) => security::cli::run(&args).context("keys"),
        Command::Report(args) => run::report(&args).context("report"),
        Command::Fly(args) => run::fly::fly(&args).context("fly"),
        Command::Sim(args) => run_node(advswarm_experiment::role::SIM, node::sim::run(&args)),
        Command::Coordinator(args) => {
            run_node(advswarm_experiment::role::COORDINATOR, node::coordinator::run(&args))
        }
        Command::Attacker(args) => {
            run_node(advswarm_experiment::role::ATTACKER, node::attacker::run(&args))
        }
        Command::Agent { robot, node } => match robot.as_slice() {
            [one] => run_node(
                &advswarm_experiment::role::agent_process(one),
                node::agent::run(&node, one),
            ),
            several => {
                let names: Vec<&str> = several.iter().map(String::as_str).collect();
                run_node(
                    &advswarm_experiment::role::host_process(&names),
                    node::agent::host::run(&node, several),
                )
            }
        },
        Command::DelayProxy(args) => netlab::cli::delay_proxy(&args),
        Command::Netlab(args) => netlab::cli::netlab(&args),
        Command::VirtualTello(args) => tello::run(&args),
        Command::Tello(args) => tello::tello(&args),
        Command::RenderDataset(args) => perception::dataset::run(&args).context("render-dataset"),
        Command::EvaluateDetector(args) => {
            perception::evaluate::run(&args).context("evaluate-detector")
        }
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            // Not eprintln!, which panics when stderr cannot be written (a log on a full disk).
            let _ = writeln!(std::io::stderr(), "error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
