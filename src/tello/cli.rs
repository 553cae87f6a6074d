//! `advswarm virtual-tello`: one or several virtual Tello EDUs on given addresses, flying in a
//! world of their own, for any SDK client (djitellopy, the Tello app's protocol, our driver).

use super::config::parse_address;
use super::fleet::VirtualFleet;
use advswarm_sim::tello::VirtualTelloConfig;
use advswarm_sim::{DroneSpec, World, WorldConfig};
use anyhow::Context;
use std::io::Write;
use std::time::{Duration, Instant};

/// Arguments of `advswarm virtual-tello`.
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
    /// No wind and no process noise: the drone holds still when told to.
    #[arg(long)]
    pub calm: bool,
    /// Seed of the world's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Runs `advswarm virtual-tello` to the end.
pub fn run(args: &VirtualTelloArgs) -> anyhow::Result<std::process::ExitCode> {
    anyhow::ensure!(args.state_hz.is_finite() && (1.0..=200.0).contains(&args.state_hz), "--state-hz must be in 1..=200");
    anyhow::ensure!(args.rate_hz.is_finite() && (5.0..=1000.0).contains(&args.rate_hz), "--rate-hz must be in 5..=1000");
    anyhow::ensure!(args.battery.is_finite() && (0.0..=100.0).contains(&args.battery), "--battery must be in 0..=100");
    let addresses = args.drones.iter().map(|d| parse_address(d)).collect::<anyhow::Result<Vec<_>>>()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(fly(args, &addresses))?;
    Ok(std::process::ExitCode::SUCCESS)
}

async fn fly(args: &VirtualTelloArgs, addresses: &[std::net::SocketAddr]) -> anyhow::Result<()> {
    let mut cfg = WorldConfig::default();
    if args.calm {
        cfg.wind.constant = [0.0; 3];
        cfg.wind.gust_sigma = 0.0;
        cfg.dynamics.accel_noise_xy = 0.0;
        cfg.dynamics.accel_noise_z = 0.0;
    }
    let drones: Vec<DroneSpec> = (0..addresses.len())
        .map(|i| DroneSpec { name: format!("tello{i}"), position: [i as f64, 0.0, 0.0], yaw: 0.0 })
        .collect();
    let mut world = World::new(&cfg, &drones, args.seed).map_err(|e| anyhow::anyhow!("world: {e}"))?;
    for i in 0..drones.len() {
        world.set_motors(i, false);
    }
    let tello_cfg = VirtualTelloConfig { battery_pct: args.battery, rc: cfg.dynamics.rc.clone(), ..Default::default() };
    let yaws = vec![0.0; addresses.len()];
    let mut fleet = VirtualFleet::bind(addresses, &yaws, &tello_cfg, args.state_hz).await?;
    {
        let mut out = std::io::stdout().lock();
        for (i, a) in fleet.addresses().iter().enumerate() {
            writeln!(out, "virtual-tello {i} {a}")?;
        }
        out.flush()?;
    }
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let started = Instant::now();
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut signal = std::pin::pin!(crate::node::shutdown_signal());
    loop {
        tokio::select! {
            _ = ticker.tick() => {}
            _ = &mut signal => break,
        }
        if args.duration_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            break;
        }
        let rc = fleet.control(&mut world);
        world.step(period.as_secs_f64(), &rc).map_err(|e| anyhow::anyhow!("world step: {e}"))?;
        fleet.send_states_sensed(&mut world);
    }
    eprintln!("virtual-tello: {}", serde_json::to_string(&fleet.stats)?);
    Ok(())
}
