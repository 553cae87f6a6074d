//! Runs Exp. 1 of the paper from a program: the shipped experiment file with two fields
//! overridden, the simulator and both agents as child processes of the `advswarm` executable,
//! and the formation error read back as numbers.
//!
//! ```text
//! cargo run --release --example run_experiment [TICKS]
//! ```
//!
//! The oracle camera stands in for the rendered frames and the detector, so that nothing but
//! the Rust toolchain is needed; drop that override to run the learned detector (ONNX Runtime:
//! `scripts/python-env`).

use advswarm_lab::runner::Runner;
use anyhow::Context;

fn main() -> anyhow::Result<()> {
    let ticks: i64 = match std::env::args().nth(1) {
        Some(arg) => arg.parse().with_context(|| format!("TICKS: {arg:?} is no number"))?,
        None => 600,
    };
    // The run's processes are subcommands of `advswarm`: found beside this example, or built.
    advswarm_testkit::executable()?;
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper/exp01.toml");
    let out = std::env::temp_dir().join(format!("advswarm-example-{}", std::process::id()));
    let finished = Runner::from_file(config)?
        .set("experiment.ticks", ticks)?
        .set("perception.source", "oracle")?
        .out(&out)
        .run()?;
    anyhow::ensure!(finished.completed(), "the run failed: {}", finished.outcome());

    let summary = &finished.summary;
    println!(
        "{} ticks of {} in {:.1} s ({})",
        summary.ticks,
        summary.experiment,
        finished.wall_s,
        out.display()
    );
    for robot in summary.robots.iter().skip(1) {
        let pair = summary.formation.pair_of(robot).context("no pair")?;
        let rms = |v: Option<f64>| v.map_or("-".to_owned(), |m| format!("{m:.3} m"));
        println!(
            "formation error of {robot} against {} (RMS over t ≥ {} s): {} on the estimates, {} on the truth",
            pair.reference,
            summary.rms_from_s,
            rms(pair.estimate.rms_m),
            rms(pair.truth.as_ref().and_then(|t| t.rms_m)),
        );
    }
    let last = finished.log_of("r2")?.pop().context("no row of r2")?;
    println!(
        "r2 at tick {}: estimate ({:.2}, {:.2}) m",
        last.tick, last.estimate.x, last.estimate.y
    );
    std::fs::remove_dir_all(&out).with_context(|| format!("cannot remove {}", out.display()))?;
    Ok(())
}
