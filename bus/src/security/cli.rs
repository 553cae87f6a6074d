//! `advswarm keys`: make and check a credentials directory for an experiment.

use super::Role;
use super::credentials::{self, Plan};
use super::layout::{self, Layout};
use advswarm_experiment::Experiment;
use advswarm_experiment::security::SecurityMode;
use std::path::PathBuf;
use std::process::ExitCode;

/// `advswarm keys …`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct KeysArgs {
    /// What to do with the keys.
    #[command(subcommand)]
    pub command: KeysCommand,
}

/// What to do with credentials.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Subcommand)]
pub enum KeysCommand {
    /// A new CA and, for every role of the experiment, a certificate, a key and a password;
    /// the router's user/password dictionary and access-control rules; a Zenoh config per role
    /// and mode. Run again to rotate all of them.
    Init(InitArgs),
    /// Whether every role's credentials in a directory are there, for this experiment, and
    /// valid now (exit 1 if not), with each certificate's expiry.
    Check(CheckArgs),
}

/// `advswarm keys init`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct InitArgs {
    /// The experiment whose roles and rights the credentials are for.
    #[arg(long)]
    pub config: PathBuf,
    /// The directory to write (created; old credentials there are replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// A host name or address clients reach a router on (repeatable), for the router's
    /// certificate; localhost, 127.0.0.1 and ::1 are always in it.
    #[arg(long = "host")]
    pub hosts: Vec<String>,
    /// Days the certificates are valid.
    #[arg(long, default_value_t = 90)]
    pub days: u32,
}

/// `advswarm keys check`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The experiment the credentials must be for.
    #[arg(long)]
    pub config: PathBuf,
    /// The credentials directory.
    #[arg(long)]
    pub dir: PathBuf,
    /// The mode to check for (default: the experiment's `[security] mode`, or tls if none).
    #[arg(long, value_enum)]
    pub mode: Option<SecurityMode>,
    /// Only this role (`sim`, `agent-r1`, …; default every role of the experiment).
    #[arg(long)]
    pub role: Option<String>,
}

/// Runs `advswarm keys`.
pub fn run(args: &KeysArgs) -> anyhow::Result<ExitCode> {
    match &args.command {
        KeysCommand::Init(a) => {
            let exp = Experiment::load(&a.config)?;
            let plan = Plan { days: a.days, router_hosts: a.hosts.clone() };
            let m = credentials::make(&exp, &a.out, &plan)?;
            println!(
                "wrote credentials for {} roles of swarm {} to {} (router valid for {}), valid {} days",
                m.roles.len(),
                m.swarm,
                a.out.display(),
                m.router_hosts.join(", "),
                a.days
            );
            Ok(ExitCode::SUCCESS)
        }
        KeysCommand::Check(a) => {
            let exp = Experiment::load(&a.config)?;
            let mode = a.mode.unwrap_or(match exp.security.mode {
                SecurityMode::None => SecurityMode::Tls,
                m => m,
            });
            let layout = Layout::new(&a.dir);
            let roles = match &a.role {
                Some(name) => vec![Role::parse(name)?],
                None => Role::all(&exp),
            };
            let mut bad = 0;
            for role in roles {
                let expiry = layout::read_cert(&layout.cert(&role))
                    .map(|c| {
                        format!(
                            "expires in {:.1} days",
                            (c.not_after - layout::now_unix()) as f64 / 86_400.0
                        )
                    })
                    .unwrap_or_else(|_| "no certificate".into());
                match layout.check(exp.swarm().as_str(), &role, mode) {
                    Ok(()) => println!("{role:<14} ok ({mode}; {expiry})"),
                    Err(e) => {
                        bad += 1;
                        println!("{role:<14} REFUSED: {e:#}");
                    }
                }
            }
            Ok(if bad == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
        }
    }
}
