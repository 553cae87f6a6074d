//! `advswarm virtual-tello`: one or several virtual Tello EDUs on given addresses, flying in a
//! world of their own, for any SDK client (djitellopy, the Tello app's protocol, our driver).
//! With `--config`, the world is an experiment's (its robots' start poses, room, landmark and
//! camera look), so a flight of that experiment against these drones sees what it would see in
//! the lab; `--truth` writes where every drone was, for scoring the flight.

use crate::tello::fleet::VirtualFleet;
use crate::tello::video_out::Look;
use advswarm_experiment::runlog::PoseRow;
use advswarm_experiment::tello::parse_address;
use advswarm_sim::render::RenderConfig;
use advswarm_sim::{DroneSpec, World, WorldConfig};
use advswarm_tello::virtual_drone::VirtualTelloConfig;
use anyhow::Context;
use std::io::Write;
use std::time::{Duration, Instant};

/// Arguments of `advswarm virtual-tello`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct VirtualTelloArgs {
    /// A drone's command address, HOST[:PORT] (port 8889 when left out; port 0 picks a free
    /// one). Repeat for several drones; each gets its own socket. The bound addresses are
    /// printed on stdout, one line per drone: `virtual-tello <index> <address>`.
    #[arg(long = "drone", required = true)]
    pub drones: Vec<String>,
    /// State datagrams per second (a real EDU sends about 10).
    #[arg(long, default_value_t = 10.0)]
    pub state_hz: f64,
    /// World steps per second.
    #[arg(long, default_value_t = 50.0)]
    pub rate_hz: f64,
    /// Stop after this many seconds (default: run until SIGINT or SIGTERM).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Battery at power-on, percent.
    #[arg(long, default_value_t = 100.0)]
    pub battery: f64,
    /// One drone's battery at power-on, ROBOT=PERCENT (repeatable; a robot of `--config`, or
    /// the drone's index without one), over `--battery`.
    #[arg(long = "battery-of", value_name = "ROBOT=PERCENT")]
    pub battery_of: Vec<String>,
    /// A drone whose camera is broken: it acknowledges `streamon` and sends no video (repeatable;
    /// a robot of `--config`, or the drone's index).
    #[arg(long = "broken-camera", value_name = "ROBOT")]
    pub broken_camera: Vec<String>,
    /// A drone in a network namespace of its own, ROBOT=NAMESPACE (repeatable; `ip netns`
    /// names, made beforehand): its sockets are opened there, so that it can be 192.168.10.1
    /// behind an interface of its own, as a Tello in direct mode (scripts/fly-virtual). Root.
    #[arg(long = "netns", value_name = "ROBOT=NAMESPACE")]
    pub netns: Vec<String>,
    /// No wind and no process noise: the drone holds still when told to.
    #[arg(long)]
    pub calm: bool,
    /// Seed of the world's noise and of the cameras' sensor noise (default: the config's, or 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// An experiment config (`advswarm fly`'s): drone i starts on the ground below robot i's
    /// position, facing its yaw, in the config's world, and its camera renders as
    /// `[perception.render]` says. One `--drone` per robot.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Write every drone's true pose at every world step to this CSV (UNIX time, robot, position
    /// robot minus landmark, attitude quaternion): what motion capture would record.
    #[arg(long)]
    pub truth: Option<std::path::PathBuf>,
}

/// Runs `advswarm virtual-tello` to the end.
pub fn run(args: &VirtualTelloArgs) -> anyhow::Result<std::process::ExitCode> {
    anyhow::ensure!(
        args.state_hz.is_finite() && (1.0..=200.0).contains(&args.state_hz),
        "--state-hz must be in 1..=200"
    );
    anyhow::ensure!(
        args.rate_hz.is_finite() && (5.0..=1000.0).contains(&args.rate_hz),
        "--rate-hz must be in 5..=1000"
    );
    anyhow::ensure!(
        args.battery.is_finite() && (0.0..=100.0).contains(&args.battery),
        "--battery must be in 0..=100"
    );
    let addresses =
        args.drones.iter().map(|d| parse_address(d)).collect::<anyhow::Result<Vec<_>>>()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(fly(args, &addresses))?;
    Ok(std::process::ExitCode::SUCCESS)
}

/// Flies the virtual Tellos on `addresses` in their world until `--duration-s`, or a signal.
async fn fly(args: &VirtualTelloArgs, addresses: &[std::net::SocketAddr]) -> anyhow::Result<()> {
    let exp = match &args.config {
        Some(path) => Some(advswarm_experiment::Experiment::load(path)?),
        None => None,
    };
    let mut cfg = exp.as_ref().map_or_else(WorldConfig::default, |e| e.world.clone());
    if args.calm {
        cfg = cfg.calm();
    }
    let drones = drone_specs(args, exp.as_ref(), addresses.len())?;
    let seed = args.seed.or(exp.as_ref().map(|e| e.experiment.seed)).unwrap_or(1);
    let mut world = World::new(&cfg, &drones, seed).context("world")?;
    for i in 0..drones.len() {
        world.set_motors(i, false);
    }
    let tello_cfg =
        VirtualTelloConfig { battery_pct: args.battery, rc: cfg.dynamics.rc, ..Default::default() };
    let yaws: Vec<f64> = drones.iter().map(|d| d.yaw).collect();
    let render = exp.as_ref().map_or_else(RenderConfig::default, |e| e.perception.render.clone());
    let look = Look::of(&world, render);
    let mut netns: Vec<Option<String>> = vec![None; drones.len()];
    for spec in &args.netns {
        let (name, ns) = spec
            .split_once('=')
            .filter(|(_, ns)| !ns.is_empty())
            .with_context(|| format!("--netns {spec:?}: expected ROBOT=NAMESPACE"))?;
        netns[drone_index(&drones, name)?] = Some(ns.to_owned());
    }
    let mut fleet =
        VirtualFleet::bind_in(addresses, &netns, &yaws, &tello_cfg, args.state_hz, look, seed)
            .await?;
    set_faults(args, &mut fleet, &drones)?;
    let mut truth = match &args.truth {
        Some(path) => Some(advswarm_experiment::runlog::RowWriter::create(path)?),
        None => None,
    };
    {
        let mut out = std::io::stdout().lock();
        for (i, a) in fleet.addresses().iter().enumerate() {
            writeln!(out, "virtual-tello {i} {a}")?;
        }
        out.flush()?;
    }
    let period = advswarm_experiment::config::period("--rate-hz", args.rate_hz)?;
    let started = Instant::now();
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut signal = std::pin::pin!(advswarm_bus::process::shutdown_signal());
    loop {
        tokio::select! {
            _ = ticker.tick() => {}
            _ = &mut signal => break,
        }
        if args.duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            break;
        }
        let rc = fleet.control(&mut world);
        world.step(period.as_secs_f64(), &rc).context("world step")?;
        fleet.send_states_sensed(&mut world);
        if let Some(w) = &mut truth {
            write_truth(w, &world, &drones)?;
        }
    }
    eprintln!("virtual-tello: {}", serde_json::to_string(&fleet.stats)?);
    Ok(())
}

/// The drones to fly, one per address: the experiment's robots on the ground below their start
/// poses, or without `--config` drones `tello0`, `tello1`… a metre apart.
fn drone_specs(
    args: &VirtualTelloArgs,
    exp: Option<&advswarm_experiment::Experiment>,
    count: usize,
) -> anyhow::Result<Vec<DroneSpec>> {
    Ok(match exp {
        Some(e) => {
            anyhow::ensure!(
                e.robots.len() == count,
                "{} has {} robots: give one --drone each, not {}",
                args.config.as_deref().map_or_else(String::new, |p| p.display().to_string()),
                e.robots.len(),
                count
            );
            // On the ground below the robots' start positions, as before a flight.
            e.robots
                .iter()
                .map(|r| DroneSpec {
                    name: r.name.clone(),
                    position: [r.position[0], r.position[1], 0.0],
                    yaw: r.yaw,
                })
                .collect()
        }
        None => (0..count)
            .map(|i| DroneSpec {
                name: format!("tello{i}"),
                position: [i as f64, 0.0, 0.0],
                yaw: 0.0,
            })
            .collect(),
    })
}

/// The index of the drone a command-line option names, by its name or its index.
fn drone_index(drones: &[DroneSpec], name: &str) -> anyhow::Result<usize> {
    drones
        .iter()
        .position(|d| d.name == name)
        .or_else(|| name.parse::<usize>().ok().filter(|&i| i < drones.len()))
        .with_context(|| format!("{name:?} is none of the drones ({})", names(drones)))
}

/// The faults the command line asks for: `--battery-of` levels, then `--broken-camera`s.
fn set_faults(
    args: &VirtualTelloArgs,
    fleet: &mut VirtualFleet,
    drones: &[DroneSpec],
) -> anyhow::Result<()> {
    for spec in &args.battery_of {
        let (name, pct) = spec
            .split_once('=')
            .with_context(|| format!("--battery-of {spec:?}: expected ROBOT=PERCENT"))?;
        let pct: f64 =
            pct.parse().ok().filter(|p: &f64| (0.0..=100.0).contains(p)).with_context(|| {
                format!("--battery-of {spec:?}: the percentage must be in 0..=100")
            })?;
        fleet.set_battery(drone_index(drones, name)?, pct);
    }
    for name in &args.broken_camera {
        fleet.break_camera(drone_index(drones, name)?);
    }
    Ok(())
}

/// One `--truth` row per drone: where the world has it now, stamped with the wall clock.
fn write_truth(
    w: &mut advswarm_experiment::runlog::RowWriter,
    world: &World,
    drones: &[DroneSpec],
) -> anyhow::Result<()> {
    let unix_s = advswarm_bus::process::unix_ns() as f64 * 1e-9;
    for (i, d) in drones.iter().enumerate() {
        let Some(t) = world.truth(i) else { continue };
        let [qw, qx, qy, qz] = t.attitude;
        let [x, y, z] = t.position;
        w.append(&PoseRow {
            unix_s,
            robot: d.name.clone(),
            x,
            y,
            z,
            qw: Some(qw),
            qx: Some(qx),
            qy: Some(qy),
            qz: Some(qz),
        })?;
    }
    Ok(())
}

/// The drones' names, for an error.
fn names(drones: &[DroneSpec]) -> String {
    drones.iter().map(|d| d.name.as_str()).collect::<Vec<_>>().join(", ")
}

/// Arguments of `advswarm tello`: talk to one drone, real or virtual, through the driver.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct TelloArgs {
    /// The drone's address, HOST[:PORT] (the SDK's 192.168.10.1:8889 in its own Wi-Fi).
    #[arg(long, default_value = "192.168.10.1")]
    pub drone: String,
    /// How long a reply may take, s (takeoff, land and moves get 20 s).
    #[arg(long, default_value_t = 1.0)]
    pub reply_timeout_s: f64,
    /// After the commands, print this many state samples (SI units, W = the start heading) as
    /// JSON lines; 0 = none.
    #[arg(long, default_value_t = 0)]
    pub state: u32,
    /// Where to receive state (the SDK's 8890; another port is told to the drone with `port`).
    #[arg(long, default_value_t = 8890)]
    pub state_port: u16,
    /// SDK commands, sent in order, each acknowledged before the next: e.g. `battery?`,
    /// `takeoff`, `"rc 0 20 0 0"`, `land`, `"ap MYNET secret"`. `command` is always sent first.
    pub commands: Vec<String>,
}

/// Runs `advswarm tello`.
pub fn tello(args: &TelloArgs) -> anyhow::Result<std::process::ExitCode> {
    use advswarm_tello::Command as Sdk;
    let drone = parse_address(&args.drone)?;
    let commands = args
        .commands
        .iter()
        .map(|c| c.parse::<Sdk>().with_context(|| format!("{c:?}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let timeout = Duration::try_from_secs_f64(args.reply_timeout_s)
        .ok()
        .filter(|d| !d.is_zero())
        .context("--reply-timeout-s must be positive")?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(async {
        use advswarm_tello::driver::{DriverConfig, Tello};
        use advswarm_tello::listener::StateListener;
        let mut cfg = DriverConfig::new(drone);
        cfg.reply_timeout = timeout;
        let listener = if args.state > 0 {
            Some(
                StateListener::bind(std::net::SocketAddr::new(
                    [0, 0, 0, 0].into(),
                    args.state_port,
                ))
                .await
                .with_context(|| format!("cannot bind the state port {}", args.state_port))?,
            )
        } else {
            None
        };
        let tello = Tello::connect(cfg).await?;
        println!("command: ok");
        let mut state = listener.as_ref().map(|l| l.register(drone.ip(), 0.0));
        if let Some(l) = &listener {
            let port = l.local_addr().port();
            if port != 8890 {
                tello.send(Sdk::Port(port, 11111)).await?;
            }
        }
        for c in commands {
            let reply = tello.send(c.clone()).await?;
            println!("{c}: {reply}");
        }
        if let Some(rx) = &mut state {
            for _ in 0..args.state {
                tokio::time::timeout(Duration::from_secs(3), rx.changed())
                    .await
                    .context("no state datagram within 3 s")?
                    .context("the state listener stopped")?;
                let Some(s) = rx.borrow_and_update().clone() else { continue };
                let (roll, pitch, yaw) = s.si.attitude.euler_angles();
                println!(
                    "{}",
                    serde_json::json!({
                        "seq": s.seq,
                        "velocity_m_s": [s.si.velocity.x, s.si.velocity.y, s.si.velocity.z],
                        "roll_pitch_yaw_rad": [roll, pitch, yaw],
                        "height_m": s.si.height(),
                        "battery_pct": s.si.battery_pct,
                        "temperature_c": s.si.temperature_c,
                    })
                );
            }
        }
        eprintln!("driver: {}", serde_json::to_string(&tello.stats())?);
        anyhow::Ok(())
    })?;
    Ok(std::process::ExitCode::SUCCESS)
}
