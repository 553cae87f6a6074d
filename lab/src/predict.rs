//! `advswarm predict CONFIG [--samples N]`: what an attack schedule will cost the estimator,
//! before any run — the expected sup and Σ of ‖P_k‖₂ (paper Table I's metrics) from the Kalman
//! filter's Riccati recursion alone (eq. kalman_filter), as a Monte Carlo over the schedule's
//! draws.
//!
//! P_k does not depend on the measured values, only on which measurements arrive and with
//! which R: so each sample runs the estimator's own predictor, updater, gate and initiation
//! (the code that flies) on noise-free measurements of a robot that follows the reference
//! velocity — hovering at its start until the first fix with `hold_until_fix` — and misses a
//! position exactly when the attacker's schedule misclassifies (the attacker's own [`Tamper`],
//! so sample s draws what `advswarm run --seed s` draws), when the oracle's `p_detect` draw
//! fails, or when the box falls outside the gate (at the start, before the filter has locked
//! on). Confidences come from `[world.oracle] confidence`, R_pos from them as in the estimator.
//! Not modelled: spurious boxes (they change which box is taken and its R, rarely whether one
//! is), latency, occlusion by the other drones and the consensus motion.

use crate::paper::{Stat, fmt_stat, stat, table_robot};
use advswarm_agent::estimator::Estimator;
use advswarm_agent::filter::{ConstantVelocity, Measurements, Predictor};
use advswarm_agent::gating::{Gate, MahalanobisGate};
use advswarm_agent::initiation::{self, TrackInit};
use advswarm_agent::linalg::spectral_norm_sym6;
use advswarm_agent::localization::{Candidate, Localizer};
use advswarm_attacker::Tamper;
use advswarm_experiment::{Experiment, LockstepClock};
use anyhow::Context;
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Most samples `advswarm predict` takes.
const MAX_SAMPLES: u64 = 1_000_000;

/// Arguments of `advswarm predict`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// The experiment file (e.g. configs/paper/exp08.toml).
    config: PathBuf,
    /// Monte Carlo samples: the schedules of seeds S, S + 1, …, S + N − 1 (those of the runs
    /// with these `--seed`s); 1 to 1 000 000.
    #[arg(long, default_value_t = 100)]
    samples: u64,
    /// S, the first seed (`--samples 1 --first-seed 7` predicts the run of `--seed 7`).
    #[arg(long, default_value_t = 1)]
    first_seed: u64,
    /// Print the prediction as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// The P metrics of one sample (one schedule draw).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Sample {
    /// sup_{k≥1} ‖P_k‖₂.
    pub(crate) sup: f64,
    /// Σ_{k≥1} ‖P_k‖₂.
    pub(crate) sum: f64,
    /// The same from the first fix on.
    pub(crate) sup_from_fix: f64,
    pub(crate) sum_from_fix: f64,
    /// Ticks without a position update.
    pub(crate) missed: u64,
    /// The first tick with a position (`None`: never).
    pub(crate) first_fix: Option<u64>,
}

/// The prediction for one robot: mean ± std over the samples.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Prediction {
    pub(crate) robot: String,
    pub(crate) samples: usize,
    pub(crate) sup_p: Option<Stat>,
    pub(crate) sum_p: Option<Stat>,
    pub(crate) sup_p_from_fix: Option<Stat>,
    pub(crate) sum_p_from_fix: Option<Stat>,
    pub(crate) missed: Option<Stat>,
    pub(crate) first_fix_tick: Option<Stat>,
}

/// What the recursion needs of an experiment, for the robot of the paper's tables.
struct Model {
    estimator: Estimator,
    predictor: ConstantVelocity,
    update: advswarm_agent::filter::UpdateKind,
    r_vel: Matrix3<f64>,
    initial: advswarm_agent::filter::GaussianState,
    init: TrackInit,
    min_dt: f64,
    tau: f64,
    dt: f64,
    /// `[experiment] dt_jitter`: each seed's ticks drawn as its run's are.
    jitter: Option<advswarm_experiment::TickJitter>,
    ticks: u64,
    start: Vector3<f64>,
    hold_until_fix: bool,
    reference: advswarm_agent::coordination::ReferenceVelocity,
    p_detect: f64,
    confidence: advswarm_sim::ConfidenceModel,
    attack: Option<(advswarm_attacker::AttackConfig, u64)>,
}

impl Model {
    fn new(exp: &Experiment, robot: &str) -> anyhow::Result<Model> {
        let index = exp.robot_index(robot).with_context(|| format!("no robot {robot}"))?;
        let est = &exp.estimator;
        let estimator = Estimator::new(est).context("[estimator]")?;
        let f = &est.filter;
        let attack = match &exp.attack {
            Some(a) if exp.attack_targets().contains(&index) => Some((a.clone(), index as u64)),
            _ => None,
        };
        Ok(Model {
            estimator,
            predictor: ConstantVelocity {
                q_pos: f.q_pos,
                q_vel: f.q_vel,
                scale_with_dt: f.q_scale_with_dt,
            },
            update: f.update,
            r_vel: Matrix3::identity() * f.r_vel,
            initial: f.initial_state(),
            init: est.init,
            min_dt: f.min_dt,
            tau: est.gate.tau,
            dt: exp.tick_s(),
            jitter: exp.experiment.dt_jitter,
            ticks: exp.experiment.ticks,
            start: Vector3::from(exp.robots[index].position),
            hold_until_fix: exp.agent.hold_until_fix,
            reference: exp.coordination.reference,
            p_detect: exp.world.oracle.p_detect,
            confidence: exp.world.oracle.confidence,
            attack,
        })
    }

    /// One sample: the recursion over the run's ticks with seed `seed`'s draws.
    fn sample(&self, seed: u64) -> anyhow::Result<Sample> {
        let tamper = match &self.attack {
            Some((cfg, stream)) => Some(Tamper::new(cfg, self.ticks, seed, *stream)?),
            None => None,
        };
        // Detection and confidence draws: their own stream, apart from every node's.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7072_6564_6963_7421);
        let clock = match &self.jitter {
            Some(j) => LockstepClock::jittered(self.dt, j, self.ticks, seed),
            None => LockstepClock::fixed(self.dt),
        };
        let localizer = self.estimator.localizer();
        let r_const = localizer.r_const();
        let mut state = self.initial;
        let mut running = self.init == TrackInit::Prior;
        let mut started = false;
        let mut truth = self.start;
        let (mut sup, mut sum, mut sup_fix, mut sum_fix) = (0.0_f64, 0.0, 0.0_f64, 0.0);
        let (mut missed, mut first_fix) = (0, None);
        for k in 0..self.ticks {
            let v_ref = self.reference.velocity(k);
            let v_ref = Vector3::new(v_ref.x, v_ref.y, 0.0);
            // A robot that holds until its first fix hovers: VIO says v = 0, so ṽ = −v_ref.
            let hovering = self.hold_until_fix && first_fix.is_none();
            let v = if hovering { Vector3::zeros() } else { v_ref };
            let misclassified = tamper.as_ref().is_some_and(|t| t.misclassification_active_at(k));
            let detected = rng.random::<f64>() < self.p_detect;
            let (u, n) = (rng.random::<f64>(), standard_normal(&mut rng));
            let conf = self.confidence.value(u, n);
            let seen = detected && !misclassified;
            let velocity = Some((v - v_ref, self.r_vel));
            let fixed = if !running {
                // `first_detection`: the first box starts the track, no gate (Estimator).
                if seen {
                    let r_pos = localizer.r_pos(conf);
                    let s = initiation::from_detection(&state, &truth, &r_pos);
                    state =
                        self.update.update(&s, &Measurements { position: None, velocity }).state;
                    running = true;
                }
                seen
            } else {
                let prior = if started {
                    self.predictor.predict(&state, clock.dt_s(k).max(self.min_dt))
                } else {
                    state
                };
                let candidate =
                    Candidate { index: 0, position: truth, r_iso: localizer.r_iso(conf) };
                let gate = MahalanobisGate::new(&prior, &r_const, self.tau);
                let admitted = seen && gate.distance2(&candidate).is_some_and(|d| gate.admits(d));
                let position = admitted.then(|| (truth, localizer.r_pos(conf)));
                let post = self.update.update(&prior, &Measurements { position, velocity });
                state = post.state;
                post.position_applied
            };
            started |= running;
            if fixed && first_fix.is_none() {
                first_fix = Some(k);
            }
            missed += u64::from(!fixed);
            let norm = spectral_norm_sym6(&state.p);
            // k ≥ 1, as the paper's sup and Σ (and the report's), and from the first fix on.
            if k >= 1 && norm.is_finite() {
                sup = sup.max(norm);
                sum += norm;
                if first_fix.is_some() {
                    sup_fix = sup_fix.max(norm);
                    sum_fix += norm;
                }
            }
            truth += v * clock.dt_s(k + 1);
        }
        Ok(Sample { sup, sum, sup_from_fix: sup_fix, sum_from_fix: sum_fix, missed, first_fix })
    }
}

/// A standard normal draw (Box–Muller), for the oracle's `normal` confidence model.
fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The samples of seeds `seeds` for the robot of the paper's tables.
pub(crate) fn samples(
    exp: &Experiment,
    seeds: impl IntoIterator<Item = u64>,
) -> anyhow::Result<(String, Vec<Sample>)> {
    let robot = table_robot(exp)?;
    let model = Model::new(exp, &robot)?;
    let samples = seeds.into_iter().map(|s| model.sample(s)).collect::<anyhow::Result<_>>()?;
    Ok((robot, samples))
}

/// The prediction over seeds `seeds` (reproduce passes its own seeds, so each sample draws
/// what the run of that seed drew).
pub(crate) fn predict(
    exp: &Experiment,
    seeds: impl IntoIterator<Item = u64>,
) -> anyhow::Result<Prediction> {
    let (robot, s) = samples(exp, seeds)?;
    Ok(Prediction {
        robot,
        samples: s.len(),
        sup_p: stat(s.iter().map(|x| x.sup)),
        sum_p: stat(s.iter().map(|x| x.sum)),
        sup_p_from_fix: stat(s.iter().filter(|x| x.first_fix.is_some()).map(|x| x.sup_from_fix)),
        sum_p_from_fix: stat(s.iter().filter(|x| x.first_fix.is_some()).map(|x| x.sum_from_fix)),
        missed: stat(s.iter().map(|x| x.missed as f64)),
        first_fix_tick: stat(s.iter().filter_map(|x| x.first_fix.map(|t| t as f64))),
    })
}

/// Runs `advswarm predict`.
pub fn run(args: &PredictArgs) -> anyhow::Result<ExitCode> {
    // A sample is about half a millisecond and its numbers are kept: a million is minutes and
    // tens of megabytes, more is a typo.
    anyhow::ensure!(
        (1..=MAX_SAMPLES).contains(&args.samples),
        "--samples must be from 1 to {MAX_SAMPLES}, not {}",
        args.samples
    );
    let exp = Experiment::load(&args.config)?;
    let started = Instant::now();
    let last = args.first_seed.checked_add(args.samples - 1).context("--first-seed too large")?;
    let p = predict(&exp, args.first_seed..=last)?;
    let took = started.elapsed().as_secs_f64();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&p)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{}: robot {}, {} ticks of {} s{}, {} samples (seeds {}..={last}) in {:.1} ms",
        exp.experiment.name,
        p.robot,
        exp.experiment.ticks,
        exp.tick_s(),
        if exp.lockstep_clock().is_jittered() { " (jittered: dt_jitter)" } else { "" },
        p.samples,
        args.first_seed,
        took * 1e3
    );
    println!("  sup ‖P_k‖₂, k ≥ 1        {}", fmt_stat(p.sup_p, 3));
    println!("  Σ ‖P_k‖₂, k ≥ 1          {}", fmt_stat(p.sum_p, 1));
    println!("  sup ‖P_k‖₂ from the fix  {}", fmt_stat(p.sup_p_from_fix, 3));
    println!("  Σ ‖P_k‖₂ from the fix    {}", fmt_stat(p.sum_p_from_fix, 1));
    println!("  missed measurements      {}", fmt_stat(p.missed, 1));
    println!("  first fix at tick        {}", fmt_stat(p.first_fix_tick, 1));
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests;
