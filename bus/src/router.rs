//! `advswarm router`: a Zenoh router (this binary in router mode, no zenohd needed), for
//! deployments across hosts: the hosts' sim, agents and attacker connect to it, and routers of
//! several sites connect to each other (docs/deploy.md).

use crate::SessionSpec;
use crate::security::Identity;
use advswarm_experiment::role::Role;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `advswarm router`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// A Zenoh JSON5 configuration file (Zenoh's own format; `mode` is forced to router).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447; overrides the file's.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoint of another router to connect to (repeatable), e.g. tcp/10.0.0.2:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Link lease, ms: how soon a silently lost link is noticed (Zenoh's default 10 000).
    #[arg(long)]
    pub lease_ms: Option<u64>,
    /// A secure bus: `usrpwd` or `tls` (the router's credentials and access-control rules from
    /// `--credentials`; with tls, `tcp/` endpoints are opened as `tls/`).
    #[arg(long, value_enum, requires = "credentials")]
    pub security: Option<advswarm_experiment::security::SecurityMode>,
    /// The credentials directory (`advswarm keys init`), whose `router` role this router takes.
    #[arg(long, requires = "security")]
    pub credentials: Option<PathBuf>,
}

/// Runs the router until SIGINT or SIGTERM.
pub fn run(args: &RouterArgs) -> anyhow::Result<ExitCode> {
    if args.config.is_none() && args.listen.is_empty() {
        anyhow::bail!("advswarm router: give --listen ENDPOINT or --config FILE.json5");
    }
    let identity = match (&args.security, &args.credentials) {
        (Some(mode), Some(dir)) if mode.is_secure() => {
            let swarm = crate::security::layout::Layout::new(dir).read_manifest()?.swarm;
            Some(Identity { mode: *mode, dir: dir.clone(), role: Role::Router(None), swarm })
        }
        _ => None,
    };
    let spec = SessionSpec {
        zenoh_config: args.config.clone(),
        mode: Some(crate::SessionMode::Router),
        connect: args.connect.clone(),
        listen: args.listen.clone(),
        lease_ms: args.lease_ms,
        identity,
        shared_memory: None,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async {
        let session = crate::open(&spec).await?;
        eprintln!(
            "advswarm router {} listening on {:?}, connecting to {:?}{}",
            session.zid(),
            spec.opened(&args.listen),
            spec.opened(&args.connect),
            match &spec.identity {
                Some(i) =>
                    format!(", {} with the access-control rules of {}", i.mode, i.dir.display()),
                None => String::new(),
            }
        );
        crate::process::shutdown_signal().await;
        if let Err(e) = session.close().await {
            tracing::warn!("closing the router: {e}");
        }
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}
