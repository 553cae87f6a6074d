//! `advswarm run` with a `[netlab]` section: each robot's agent in its own network namespace,
//! the lab's Zenoh routers (`advswarm router`) in theirs, joined by veth pairs; the real links
//! follow σ(t), and router faults are injected on schedule.
//!
//! Two networks, as on real robots: the *communication network* (veths and routers, impaired
//! by loss, delay and partitions) carries the robots' states and liveliness; the *world* link
//! (the sim's sensor data, commands and clock — a drone's onboard links) reaches each agent
//! over a Unix socket of the launcher's router, which crosses namespaces untouched.
//!
//! Link state: a link is up while some edge of the graph in force needs it (an edge's path
//! through the router tree crosses it), so a graph that splits into components cuts the real
//! link between them, and healing the graph brings it back.

use super::process::Child;
use crate::netlab::{Lab, LabSpec};
use advswarm_experiment::Experiment;
use advswarm_experiment::role::Role;
use advswarm_experiment::stats::NetlabStats;
use advswarm_experiment::topology::Graph;
use anyhow::Context;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The port hosts (and other routers) reach a lab router on.
const ROUTER_PORT: u16 = 7447;
/// The router's own port behind its delaying proxies.
const UPSTREAM_PORT: u16 = 7448;

/// A lab router fault in progress: killed at, restart due at.
struct Outage {
    router: String,
    restart_at: Instant,
}

/// The running lab of one experiment.
pub struct LabRun {
    lab: Lab,
    exe: PathBuf,
    out: PathBuf,
    lease_ms: Option<u64>,
    /// A secure bus: its mode and the run's credentials, for every lab router.
    security: Option<(advswarm_experiment::security::SecurityMode, PathBuf)>,
    /// Router and proxy processes (restarted routers replace their entry).
    pub children: Vec<Child>,
    /// The Unix socket of the launcher's router the agents reach the world through.
    pub world_socket: PathBuf,
    /// First tick of the graph the links were last set for.
    applied: Option<u64>,
    /// Faults not yet injected (sorted by time) and outages in progress.
    faults: Vec<advswarm_experiment::netlab::FaultSpec>,
    outages: Vec<Outage>,
    /// What happened, for the run statistics.
    pub events: Vec<serde_json::Value>,
}

impl LabRun {
    /// Builds the lab and starts its routers (and proxies, with delay or jitter).
    /// On a secure bus every lab router takes the run's `credentials` and enforces their rules.
    pub fn start(
        spec: &LabSpec,
        exp: &Experiment,
        out: &Path,
        credentials: Option<&Path>,
    ) -> anyhow::Result<LabRun> {
        Lab::preflight()?;
        match crate::netlab::cleanup_stale() {
            Ok(removed) if !removed.is_empty() => {
                tracing::warn!(
                    "removed namespaces of earlier labs whose owner is gone: {removed:?}"
                )
            }
            Ok(_) => {}
            Err(e) => tracing::warn!("cleaning up stale labs: {e:#}"),
        }
        let tag = Lab::new_tag();
        let lab = Lab::build(spec, &tag).context("building the network lab")?;
        let exe = super::binary::child_executable()?.path().to_owned();
        let faults = exp.router_faults();
        let mut run = LabRun {
            world_socket: std::env::temp_dir().join(format!("advswarm-{tag}.sock")),
            lab,
            exe,
            out: out.to_owned(),
            lease_ms: exp.network.lease_ms,
            security: credentials.map(|d| (exp.security.mode, d.to_owned())),
            children: Vec::new(),
            applied: None,
            faults,
            outages: Vec::new(),
            events: Vec::new(),
        };
        for r in &spec.routers {
            run.start_router(&r.name)?;
            if spec.delay_ms > 0.0 || spec.jitter_ms > 0.0 {
                run.start_proxies(&r.name, exp.experiment.seed)?;
            }
        }
        Ok(run)
    }

    fn delayed(&self) -> bool {
        let s = self.lab.spec();
        s.delay_ms > 0.0 || s.jitter_ms > 0.0
    }

    /// `advswarm router` in its namespace: listening on every link address (or behind the
    /// proxies on loopback), connecting to the routers its spec links it to.
    fn start_router(&mut self, name: &str) -> anyhow::Result<()> {
        let mut cmd = self.lab.command(name, &self.exe);
        cmd.arg("router");
        if self.delayed() {
            cmd.args(["--listen", &format!("tcp/127.0.0.1:{UPSTREAM_PORT}")]);
        } else {
            cmd.args(["--listen", &format!("tcp/0.0.0.0:{ROUTER_PORT}")]);
        }
        let spec = self.lab.spec().clone();
        let me = spec.routers.iter().find(|r| r.name == name).context("unknown router")?;
        for other in &me.links {
            let ip = self
                .lab
                .router_ip(other, name)
                .with_context(|| format!("no link {name}–{other}"))?;
            cmd.args(["--connect", &format!("tcp/{ip}:{ROUTER_PORT}")]);
        }
        if let Some(l) = self.lease_ms {
            cmd.args(["--lease-ms", &l.to_string()]);
        }
        if let Some((mode, dir)) = &self.security {
            cmd.args(["--security", mode.as_str(), "--credentials"]).arg(dir);
        }
        self.children.push(Child::spawn_command(
            Role::Router(Some(name.to_owned())),
            cmd,
            &self.out,
        )?);
        Ok(())
    }

    /// One delaying proxy per link address of the router, forwarding to its loopback listener.
    fn start_proxies(&mut self, router: &str, seed: u64) -> anyhow::Result<()> {
        let peers: Vec<String> = self
            .lab
            .links()
            .iter()
            .filter_map(|l| {
                if l.a == router {
                    Some(l.b.clone())
                } else if l.b == router {
                    Some(l.a.clone())
                } else {
                    None
                }
            })
            .collect();
        for (i, peer) in peers.iter().enumerate() {
            let ip = self
                .lab
                .router_ip(router, peer)
                .with_context(|| format!("no link {router}–{peer}"))?;
            let listen = SocketAddr::from((ip, ROUTER_PORT));
            let upstream = SocketAddr::from((Ipv4Addr::LOCALHOST, UPSTREAM_PORT));
            let cmd: Command =
                self.lab.delay_proxy_command(router, &self.exe, listen, upstream, seed + i as u64);
            self.children.push(Child::spawn_command(
                Role::Proxy(format!("{router}-{peer}")),
                cmd,
                &self.out,
            )?);
        }
        Ok(())
    }

    /// The namespace robot `name`'s agent runs in.
    pub fn netns(&self, robot: &str) -> Option<String> {
        self.lab.netns(robot).map(str::to_owned)
    }

    /// The endpoint the agents reach the world through (the launcher's loopback is out of
    /// reach from a namespace; the Unix socket is not).
    pub fn world_endpoint(&self) -> String {
        format!("unixsock-stream/{}", self.world_socket.display())
    }

    /// The agent's extra arguments: its communication-network router.
    pub fn agent_args(&self, robot: &str) -> anyhow::Result<Vec<String>> {
        let router = &self
            .lab
            .spec()
            .hosts
            .iter()
            .find(|h| h.name == robot)
            .with_context(|| format!("robot {robot} has no [netlab] host"))?
            .router;
        let ip = self
            .lab
            .router_ip(router, robot)
            .with_context(|| format!("no link {router}–{robot}"))?;
        Ok(vec!["--comm-connect".into(), format!("tcp/{ip}:{ROUTER_PORT}")])
    }

    /// Sets every link for the graph in force at tick k (once per graph).
    pub fn follow(&mut self, exp: &Experiment, k: u64, t_s: f64) -> anyhow::Result<()> {
        if !self.lab.spec().follow_topology {
            return Ok(());
        }
        let Some(segment) = exp.schedule().at(k) else { return Ok(()) };
        if self.applied == Some(segment.from_tick) {
            return Ok(());
        }
        self.applied = Some(segment.from_tick);
        self.set_links_for(exp, &segment.graph.clone(), t_s)
    }

    fn set_links_for(&mut self, exp: &Experiment, graph: &Graph, t_s: f64) -> anyhow::Result<()> {
        let pairs: Vec<(String, String)> = graph
            .edges()
            .into_iter()
            .map(|(i, j)| (exp.robots[i].name.clone(), exp.robots[j].name.clone()))
            .collect();
        let needed = self.lab.needed_links(&pairs);
        for (index, need) in needed.into_iter().enumerate() {
            let link = &self.lab.links()[index];
            if link.up != need {
                let what = format!("{}–{}", link.a, link.b);
                self.lab.set_link(index, need).with_context(|| format!("setting link {what}"))?;
                tracing::info!("t = {t_s:.2} s: link {what} {}", if need { "up" } else { "down" });
                self.events.push(serde_json::json!({
                    "t_s": t_s, "link": what, "up": need,
                }));
            }
        }
        Ok(())
    }

    /// Injects due router faults (SIGKILL, restart after `down_s`) at run time `t_s`; returns
    /// whether a router was restarted (a new process, whose pid processes.json must name).
    pub fn faults(&mut self, t_s: f64) -> anyhow::Result<bool> {
        while self.faults.first().is_some_and(|f| f.at_s <= t_s) {
            let f = self.faults.remove(0);
            if let Some(c) = self
                .children
                .iter_mut()
                .find(|c| c.role == Role::Router(Some(f.router.clone())) && c.running())
            {
                c.kill_now();
                eprintln!(
                    "  t = {t_s:.2} s: killed router {} (restart in {} s)",
                    f.router, f.down_s
                );
                self.events
                    .push(serde_json::json!({ "t_s": t_s, "router": f.router, "killed": true }));
            }
            self.outages.push(Outage {
                router: f.router.clone(),
                restart_at: Instant::now() + advswarm_experiment::config::clamped(f.down_s),
            });
        }
        let due: Vec<String> = self
            .outages
            .iter()
            .filter(|o| o.restart_at <= Instant::now())
            .map(|o| o.router.clone())
            .collect();
        self.outages.retain(|o| o.restart_at > Instant::now());
        let restarted = !due.is_empty();
        for router in due {
            self.children.retain(|c| c.role != Role::Router(Some(router.clone())) || c.running());
            self.start_router(&router)?;
            eprintln!("  t = {t_s:.2} s: restarted router {router}");
            self.events
                .push(serde_json::json!({ "t_s": t_s, "router": router, "restarted": true }));
        }
        Ok(restarted)
    }

    /// A lab process that exited on its own (not by an injected fault): what it was, how it
    /// ended and its death report; each one once.
    pub fn unexpected_death(&mut self) -> Option<(Role, std::process::ExitStatus, String)> {
        for c in &mut self.children {
            if let Ok(Some(status)) = c.poll()
                && !c.reported
                && !c.killed_on_purpose()
            {
                c.reported = true;
                return Some((c.role.clone(), status, c.death_report(status)));
            }
        }
        None
    }

    /// Stops the lab's processes and removes every namespace and veth.
    pub async fn stop(mut self) -> NetlabStats {
        super::process::stop_all(&mut self.children).await;
        let processes = self.children.iter().map(Child::status).collect();
        let lab = self.lab.describe();
        let teardown_error = self.lab.teardown().map_err(|e| format!("{e:#}")).err();
        let _ = std::fs::remove_file(&self.world_socket);
        NetlabStats { lab, events: std::mem::take(&mut self.events), processes, teardown_error }
    }
}
