//! The launcher's child processes: spawning the simulator and the agents (this same binary with
//! another subcommand), watching them, reporting a death with the last lines it wrote, and
//! stopping them with SIGTERM (then SIGKILL) so that none outlives the run.
//!
//! No child outlives the launcher, however it ends: each gets a parent-death signal (SIGKILL
//! from the kernel when the launcher dies, even of SIGKILL) and its own process group, which the
//! launcher signals as a whole — on the way out ([`stop_all`]) and when a [`Child`] is dropped
//! still running (an error or a panic between spawn and stop).

use super::tee::Tee;
use advswarm_experiment::Experiment;
use advswarm_experiment::role::Role;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::stats::{ProcessStats, ProcessStatus};
use anyhow::Context;
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Arguments every child gets.
#[derive(Debug, Clone)]
pub struct CommonArgs {
    /// The run's copy of the experiment file.
    pub config: PathBuf,
    /// The run's seed.
    pub seed: u64,
    /// The run's nonce (`--run-id`): every message of the run carries it, and every process
    /// refuses another run's.
    pub run_id: u64,
    /// The run's output directory.
    pub out: PathBuf,
    /// Zenoh endpoints to connect to.
    pub connect: Vec<String>,
    /// `ROBOT=HOST:PORT` Tello addresses (`--tello`), for the simulator's virtual Tellos and
    /// the agents that fly them.
    pub tello: Vec<String>,
    /// The run's credentials directory on a secure bus (`--credentials`).
    pub credentials: Option<PathBuf>,
}

impl CommonArgs {
    /// `--config FILE --seed S --run-id N --out DIR --connect EP… [--credentials DIR]`: what
    /// every child is told, and what an agent that is another program gets after `--robot R`.
    pub fn args(&self) -> Vec<std::ffi::OsString> {
        let mut out: Vec<std::ffi::OsString> = vec![
            "--config".into(),
            self.config.clone().into(),
            "--seed".into(),
            self.seed.to_string().into(),
            "--run-id".into(),
            self.run_id.to_string().into(),
            "--out".into(),
            self.out.clone().into(),
        ];
        for endpoint in &self.connect {
            out.extend(["--connect".into(), endpoint.into()]);
        }
        if let Some(dir) = &self.credentials {
            out.extend(["--credentials".into(), dir.clone().into()]);
        }
        out
    }

    /// What an agent of `robot` is started with: `--robot R` and [`CommonArgs::args`].
    pub fn agent_args(&self, robot: &advswarm_protocol::RobotId) -> Vec<std::ffi::OsString> {
        let mut out: Vec<std::ffi::OsString> = vec!["--robot".into(), robot.as_str().into()];
        out.extend(self.args());
        out
    }
}

/// An agent process hosting several robots: its name and robots.
struct Host<'a> {
    name: String,
    robots: &'a [advswarm_protocol::RobotId],
}

/// A spawned child with its log file.
pub struct Child {
    /// What it is (a host of several robots' agents: the first robot's agent).
    pub role: Role,
    /// Its process name: the role's, or a host's `agents-<first>-<last>`.
    pub name: String,
    /// The robots whose agents it runs (none for a process that is not an agent).
    pub robots: Vec<advswarm_protocol::RobotId>,
    child: std::process::Child,
    log: PathBuf,
    /// Its stdout and stderr, on their way to `log`.
    output: Tee,
    status: Option<ExitStatus>,
    /// Whether its death was already reported.
    pub reported: bool,
    /// Killed by [`Child::kill_now`] (an injected fault), not dead on its own.
    killed: bool,
}

impl Child {
    /// Spawns `advswarm sim …` or `advswarm agent --robot R …`, stdout and stderr to
    /// `<out>/logs/<name>.log` (through the launcher, [`Child::spawn_command`]).
    pub fn spawn(role: Role, common: &CommonArgs) -> anyhow::Result<Self> {
        Self::spawn_in(role, common, None, &[])
    }

    /// As [`Child::spawn`], inside the network namespace `netns` when given, with `extra`
    /// arguments after the common ones.
    pub fn spawn_in(
        role: Role,
        common: &CommonArgs,
        netns: Option<&str>,
        extra: &[String],
    ) -> anyhow::Result<Self> {
        Self::spawn_as(role, None, common, netns, extra, None)
    }

    /// `advswarm play FILE --lockstep` in the world's seat (the simulator's role and process
    /// name: its truth log, stats file and place in the verdict), for `run --play`.
    pub fn spawn_player(common: &CommonArgs, recording: &Path) -> anyhow::Result<Self> {
        Self::spawn_as(Role::Sim, Some(recording), common, None, &["--lockstep".to_owned()], None)
    }

    /// `advswarm agent --robot R1 --robot R2 …`: one process hosting the agents of `robots`
    /// (`[agent] robots_per_process`), named `agents-<first>-<last>`.
    pub fn spawn_host(
        robots: &[advswarm_protocol::RobotId],
        common: &CommonArgs,
    ) -> anyhow::Result<Self> {
        let (first, rest) = robots.split_first().context("an agent host with no robot")?;
        let extra: Vec<String> =
            rest.iter().flat_map(|r| ["--robot".to_owned(), r.as_str().to_owned()]).collect();
        let names: Vec<&str> = robots.iter().map(|r| r.as_str()).collect();
        let host = Host { name: advswarm_experiment::role::host_process(&names), robots };
        Self::spawn_as(Role::Agent(first.clone()), None, common, None, &extra, Some(host))
    }

    fn spawn_as(
        role: Role,
        recording: Option<&Path>,
        common: &CommonArgs,
        netns: Option<&str>,
        extra: &[String],
        host: Option<Host>,
    ) -> anyhow::Result<Self> {
        let exe = super::binary::child_executable()?;
        let mut cmd = match netns {
            Some(ns) => {
                // `ip netns exec` execs the program: the pid we hold is the agent's own.
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns]).arg(exe.path());
                c
            }
            None => exe.command(),
        };
        match &role {
            Role::Sim if recording.is_some() => {
                cmd.arg("play").args(recording);
            }
            Role::Sim => {
                cmd.arg("sim");
            }
            Role::Coordinator => {
                cmd.arg("coordinator");
            }
            Role::Agent(robot) => {
                cmd.args(["agent", "--robot", robot.as_str()]);
            }
            Role::Attacker => {
                cmd.arg("attacker");
            }
            Role::Router(_) | Role::Proxy(_) | Role::Observer => {
                anyhow::bail!("use Child::spawn_command for {}", role.name())
            }
        }
        cmd.args(common.args());
        if matches!(role, Role::Sim | Role::Coordinator | Role::Agent(_)) && recording.is_none() {
            for t in &common.tello {
                cmd.arg("--tello").arg(t);
            }
        }
        cmd.args(extra);
        match host {
            Some(h) => Self::spawn_named(role, h.name, h.robots.to_vec(), cmd, &common.out),
            None => Self::spawn_command(role, cmd, &common.out),
        }
    }

    /// `[[robots]] agent = { command = [...] }`: the program `argv` for `robot`, with
    /// [`CommonArgs::agent_args`] after its own arguments, as process `agent-<robot>`.
    pub fn spawn_program(
        robot: &advswarm_protocol::RobotId,
        argv: &[String],
        common: &CommonArgs,
    ) -> anyhow::Result<Self> {
        let (program, own) = argv.split_first().context("an agent command with no program")?;
        let mut cmd = Command::new(program);
        cmd.args(own).args(common.agent_args(robot));
        Self::spawn_command(Role::Agent(robot.clone()), cmd, &common.out)
            .with_context(|| format!("{}'s agent is {argv:?}", robot.as_str()))
    }

    /// Spawns a prepared command as `role`, stdout and stderr through the launcher ([`Tee`])
    /// to `<out>/logs/<name>.log`.
    pub fn spawn_command(role: Role, cmd: Command, out: &Path) -> anyhow::Result<Self> {
        let robots = match &role {
            Role::Agent(robot) => vec![robot.clone()],
            _ => Vec::new(),
        };
        Self::spawn_named(role.clone(), role.name(), robots, cmd, out)
    }

    fn spawn_named(
        role: Role,
        name: String,
        robots: Vec<advswarm_protocol::RobotId>,
        mut cmd: Command,
        out: &Path,
    ) -> anyhow::Result<Self> {
        let log = RunDir::new(out).process_log(&name);
        let file = File::options()
            .create(true)
            .append(true)
            .open(&log)
            .with_context(|| format!("cannot create {}", log.display()))?;
        let (reader, writer) = std::io::pipe().context("cannot create a pipe for a child")?;
        cmd.stdin(Stdio::null()).stdout(writer.try_clone()?).stderr(writer);
        if std::env::var_os("RUST_LOG").is_none() {
            cmd.env("RUST_LOG", "warn");
        }
        die_with_launcher(&mut cmd);
        let child = cmd.spawn().with_context(|| format!("cannot start {name}"))?;
        // The command holds our copies of the pipe's writing end: without dropping them the
        // log would never see the end of the child's output.
        drop(cmd);
        let output = Tee::start(reader, file, log.clone())?;
        Ok(Self {
            role,
            name,
            robots,
            child,
            log,
            output,
            status: None,
            reported: false,
            killed: false,
        })
    }

    /// The exit status once the child has exited (non-blocking).
    pub fn poll(&mut self) -> anyhow::Result<Option<ExitStatus>> {
        if self.status.is_none() {
            self.status =
                self.child.try_wait().with_context(|| format!("waiting for {}", self.name))?;
        }
        Ok(self.status)
    }

    /// SIGKILL now (an injected fault) and reap it.
    pub fn kill_now(&mut self) {
        self.killed = true;
        self.kill_and_reap();
    }

    /// Sends `signal` to the child's process group while the child is unreaped (its pid, and so
    /// its group id, cannot have been reused yet); `false` once it is reaped or gone.
    fn signal_group(&mut self, signal: Signal) -> bool {
        if !matches!(self.poll(), Ok(None)) {
            return false;
        }
        let Ok(pgid) = i32::try_from(self.child.id()) else { return false };
        // ESRCH (already gone) is fine; anything else leaves the direct kill below.
        killpg(Pid::from_raw(pgid), signal).is_ok()
    }

    /// SIGKILL to its whole group (its own pid too, should the group be gone), then reap it.
    fn kill_and_reap(&mut self) {
        if !self.signal_group(Signal::SIGKILL) {
            let _ = self.child.kill();
        }
        if self.status.is_none()
            && let Ok(s) = self.child.wait()
        {
            self.status = Some(s);
        }
    }

    /// SIGSTOP (`stop`) or SIGCONT to its process group (an injected pause).
    pub fn pause(&mut self, stop: bool) {
        self.signal_group(if stop { Signal::SIGSTOP } else { Signal::SIGCONT });
    }

    /// Whether [`Child::kill_now`] ended it.
    pub fn killed_on_purpose(&self) -> bool {
        self.killed
    }

    /// Whether it is still running.
    pub fn running(&self) -> bool {
        self.status.is_none()
    }

    /// "agent-r2 died (signal 9); last lines of …/logs/agent-r2.log: …", from what the
    /// launcher read of its output (there even when the log could not be written, as said).
    pub fn death_report(&self, status: ExitStatus) -> String {
        let (tail, log_error) = self.output.last_lines();
        let mut lines: Vec<String> = tail.iter().map(|l| format!("  {l}")).collect();
        if lines.is_empty() {
            lines.push("  (nothing logged)".into());
        }
        if let Some(e) = log_error {
            lines.push(format!("  ({e})"));
        }
        format!(
            "{} died ({status}); last lines of {}:\n{}",
            self.name,
            self.log.display(),
            lines.join("\n")
        )
    }

    /// Name, pid and exit status, for processes.json and summary.json.
    pub fn status(&self) -> ProcessStatus {
        ProcessStatus {
            process: self.name.clone(),
            pid: self.child.id(),
            exit: self.status.map(|s| s.to_string()),
            success: self.status.map(|s| s.success()),
        }
    }
}

impl Drop for Child {
    /// A child still running when its handle goes (an error or a panic in the launcher before
    /// [`stop_all`]) is killed with its group: no path out of the launcher leaves one behind.
    fn drop(&mut self) {
        if matches!(self.poll(), Ok(None)) {
            tracing::warn!("{} still running as the launcher lets go of it: killing it", self.name);
            self.kill_and_reap();
        }
    }
}

/// Makes the child die with the launcher and gives it a process group of its own.
///
/// The parent-death signal covers the launcher's own death by SIGKILL (or a crash), where no
/// code of ours runs: the kernel sends SIGKILL to the child. It fires when the *thread* that
/// spawned the child ends, so children are spawned only from the thread that runs the
/// launcher's `block_on` (the main thread), which lives as long as the launcher. It is kept
/// across `ip netns exec` (not set-uid): the lab's processes get it too. Its own process group
/// lets the launcher signal the child and anything it starts as one ([`stop_all`]), and keeps
/// a terminal's Ctrl-C on the launcher alone, which then stops the children in order.
fn die_with_launcher(cmd: &mut Command) {
    let launcher = std::process::id();
    cmd.process_group(0);
    // SAFETY: the closure runs in the child between fork and exec, where only async-signal-safe
    // calls are allowed: prctl, getppid and _exit are, and it allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            let sigkill = libc::SIGKILL as libc::c_ulong;
            if libc::prctl(libc::PR_SET_PDEATHSIG, sigkill, 0, 0, 0) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            // The launcher may have died between fork and prctl: then no signal will come, and
            // the child was reparented already.
            if u32::try_from(libc::getppid()).ok() != Some(launcher) {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

/// Sends SIGTERM to every child still running (to its whole process group), waits up to 3 s,
/// then SIGKILLs the groups that are left.
pub async fn stop_all(children: &mut [Child]) {
    stop_all_within(children, STOP_GRACE, std::future::pending()).await;
}

/// How long children get to exit on SIGTERM before SIGKILL.
pub const STOP_GRACE: Duration = Duration::from_secs(3);

/// [`stop_all`] with `grace` before SIGKILL (drones in the air need a landing's time: an agent
/// killed while it waits for `land` to be acknowledged writes no stats). When `again` resolves
/// meanwhile (the operator's second Ctrl-C), every child still running gets SIGTERM once more:
/// an agent that is landing takes it as `emergency` (motors off at once).
pub async fn stop_all_within(
    children: &mut [Child],
    grace: Duration,
    again: impl Future<Output = &'static str>,
) {
    let term = |children: &mut [Child]| {
        for c in children.iter_mut() {
            if !c.signal_group(Signal::SIGTERM) && matches!(c.poll(), Ok(None)) {
                // The group is gone but the child is not (it left it): signal it alone.
                if let Ok(pid) = i32::try_from(c.child.id()) {
                    let _ = nix::sys::signal::kill(Pid::from_raw(pid), Signal::SIGTERM);
                }
            }
        }
    };
    term(children);
    let deadline = Instant::now() + grace;
    let mut again = std::pin::pin!(again);
    let mut said_again = false;
    while Instant::now() < deadline
        && children.iter_mut().any(|c| c.poll().ok().flatten().is_none())
    {
        tokio::select! {
            name = &mut again, if !said_again => {
                said_again = true;
                eprintln!("{name} again: SIGTERM again to every process still running (emergency for drones in the air)");
                term(children);
            }
            () = tokio::time::sleep(Duration::from_millis(20)) => {}
        }
    }
    for c in children.iter_mut() {
        if c.poll().ok().flatten().is_none() {
            tracing::warn!("{} ignored SIGTERM; killing it", c.name);
            c.kill_and_reap();
        }
    }
}

/// Replaces port 0 of a `tcp/<ip>:0` endpoint with a free port on that address.
pub fn resolve_listen(listen: &str) -> anyhow::Result<String> {
    let Some(addr) = listen.strip_prefix("tcp/") else { return Ok(listen.to_owned()) };
    let Some((ip, "0")) = addr.rsplit_once(':') else { return Ok(listen.to_owned()) };
    let probe = std::net::TcpListener::bind((ip, 0))
        .with_context(|| format!("cannot bind {ip} to find a free port"))?;
    let port = probe.local_addr()?.port();
    Ok(format!("tcp/{ip}:{port}"))
}

/// Loopback addresses for the virtual Tellos: a free UDP port on 127.0.0.1 for every robot, as
/// `ROBOT=127.0.0.1:PORT` (they override `robots[i].tello`, which names the real drones, so
/// one config flies virtual first and real after).
pub fn virtual_tello_addresses(exp: &Experiment) -> anyhow::Result<Vec<String>> {
    if !exp.tello.as_ref().is_some_and(|t| t.virtual_drones) {
        return Ok(Vec::new());
    }
    // Hold every probe until all are chosen, so no two robots get the same port.
    let mut probes = Vec::new();
    let mut out = Vec::new();
    for r in &exp.robots {
        let probe = std::net::UdpSocket::bind(("127.0.0.1", 0))
            .context("cannot bind 127.0.0.1 to find a free UDP port")?;
        out.push(format!("{}={}", r.name, probe.local_addr()?));
        probes.push(probe);
    }
    Ok(out)
}

/// The stats files the run's processes wrote. A process that died (or, across hosts, whose file
/// was not copied) has none: the report goes on without it, so a missing or unreadable file
/// is left out, with a warning naming it.
pub fn collect_stats(run: &RunDir, exp: &Experiment) -> ProcessStats {
    fn optional<T>(read: anyhow::Result<T>, path: &Path) -> Option<T> {
        match read {
            Ok(v) => Some(v),
            Err(_) if !path.exists() => None,
            Err(e) => {
                tracing::warn!("leaving a stats file out of the report: {e:#}");
                None
            }
        }
    }
    let mut stats = ProcessStats {
        sim: optional(run.read_sim_stats(), &run.sim_stats()),
        attacker: optional(run.read_attacker_stats(), &run.attacker_stats()),
        agents: Default::default(),
    };
    for r in &exp.robots {
        if let Some(a) = optional(run.read_agent_stats(&r.name), &run.agent_stats(&r.name)) {
            stats.agents.insert(r.name.clone(), a);
        }
    }
    stats
}
