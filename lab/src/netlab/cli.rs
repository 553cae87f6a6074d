//! The `delay-proxy` and `netlab` subcommands.
//!
//! By hand (as root):
//!
//! ```text
//! advswarm netlab up lab.toml --tag demo     # builds it, prints JSON, leaves it up
//! ip netns exec demo-r1 advswarm delay-proxy --listen 10.201.0.1:7448 \
//!     --upstream 127.0.0.1:7447 --delay-ms 20 --jitter-ms 5
//! ip netns exec demo-h1 ping 10.201.0.6      # any program, in a host's namespace
//! advswarm netlab down --tag demo            # removes it
//! advswarm netlab cleanup                    # removes labs whose owner process died
//! ```
//!
//! `lab.toml` holds a `[netlab]` table (an experiment file with one works as is):
//!
//! ```toml
//! [netlab]
//! loss_percent = 1.0
//! routers = [{ name = "r1", links = ["r2"] }, { name = "r2" }]
//! hosts = [{ name = "a", router = "r1" }, { name = "b", router = "r2" }]
//! ```

use super::{Lab, LabSpec};
use anyhow::Context;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// `advswarm delay-proxy`: forwards TCP with a fixed delay plus jitter until SIGINT/SIGTERM.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct DelayProxyArgs {
    /// Address to accept connections on.
    #[arg(long)]
    pub listen: SocketAddr,
    /// Address to forward each connection to.
    #[arg(long)]
    pub upstream: SocketAddr,
    /// Delay added to every chunk, each direction, ms.
    #[arg(long)]
    pub delay_ms: f64,
    /// Extra delay, uniform in 0..jitter, ms (byte order is kept).
    #[arg(long, default_value_t = 0.0)]
    pub jitter_ms: f64,
    /// Seed of the jitter.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// `advswarm netlab …`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct NetlabArgs {
    #[command(subcommand)]
    command: NetlabCommand,
}

// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Subcommand)]
enum NetlabCommand {
    /// Build a lab from the `[netlab]` table of a TOML file, print it as JSON and leave it up
    /// (until `netlab down`; `netlab cleanup` leaves it alone).
    Up {
        /// TOML file with a `[netlab]` table.
        spec: PathBuf,
        /// Tag: namespaces are `<tag>-<name>` (1-8 lowercase letters or digits; default random).
        #[arg(long)]
        tag: Option<String>,
    },
    /// Remove a lab built by `netlab up`.
    Down {
        /// The lab's tag.
        #[arg(long)]
        tag: String,
    },
    /// Remove the labs whose owner process is gone (not those from `netlab up`).
    Cleanup,
}

fn millis(what: &str, ms: f64) -> anyhow::Result<Duration> {
    Duration::try_from_secs_f64(ms / 1e3)
        .map_err(|_| anyhow::anyhow!("{what} = {ms} ms is not a duration"))
}

/// Runs the proxy on a small runtime until a signal.
pub fn delay_proxy(args: &DelayProxyArgs) -> anyhow::Result<ExitCode> {
    let delay = millis("--delay-ms", args.delay_ms)?;
    let jitter = millis("--jitter-ms", args.jitter_ms)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("delay-proxy: cannot start the async runtime")?;
    let stats = runtime.block_on(async {
        tracing::info!(
            "delay proxy {} -> {}: {delay:?} + U(0, {jitter:?})",
            args.listen,
            args.upstream
        );
        super::proxy::run_delay_proxy(
            args.listen,
            args.upstream,
            delay,
            jitter,
            args.seed,
            advswarm_bus::process::shutdown_signal(),
        )
        .await
    })?;
    let get = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
    tracing::info!(
        "delay proxy: {} connections ({} upstream connects failed), {} bytes up, {} down",
        get(&stats.connections),
        get(&stats.failed_connects),
        get(&stats.bytes_up),
        get(&stats.bytes_down)
    );
    Ok(ExitCode::SUCCESS)
}

/// `netlab up|down|cleanup`.
pub fn netlab(args: &NetlabArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        NetlabCommand::Up { spec, tag } => {
            let text = std::fs::read_to_string(spec)
                .with_context(|| format!("cannot read {}", spec.display()))?;
            let lab_spec =
                LabSpec::from_toml(&text).with_context(|| format!("in {}", spec.display()))?;
            Lab::preflight()?;
            let tag = tag.clone().unwrap_or_else(Lab::new_tag);
            let lab = Lab::build(&lab_spec, &tag)?;
            println!("{}", serde_json::to_string_pretty(&lab.describe())?);
            lab.persist()?;
        }
        NetlabCommand::Down { tag } => {
            for ns in super::remove(tag)? {
                eprintln!("removed {ns}");
            }
        }
        NetlabCommand::Cleanup => {
            for ns in super::cleanup_stale()? {
                eprintln!("removed {ns}");
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
