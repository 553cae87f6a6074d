//! What the paper's tables are about: the robot of an experiment's row ([`table_robot`]), and a
//! metric's mean ± sample standard deviation over the seeds of a row ([`Stat`]), shared by
//! `reproduce`, `predict`, `compare-attacks` and `compare-defences`.

use advswarm_experiment::Experiment;
use anyhow::Context;
use serde::Serialize;

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Stat {
    /// The mean.
    pub mean: f64,
    /// The sample standard deviation (0 for one value).
    pub std: f64,
    /// How many values.
    pub n: usize,
}

/// The mean and sample standard deviation of the finite `values`; None without one.
pub fn stat(values: impl IntoIterator<Item = f64>) -> Option<Stat> {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    Some(Stat { mean, std: var.sqrt(), n })
}

/// `mean ± std` to `digits` decimals (the mean alone for one value, `–` for none).
pub fn fmt_stat(s: Option<Stat>, digits: usize) -> String {
    match s {
        // One run has no spread to show.
        Some(s) if s.n < 2 => format!("{:.*}", digits, s.mean),
        Some(s) => format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
        None => "–".into(),
    }
}

/// The robot the paper's tables are about in experiment `exp`: the attack's (first) target,
/// and without an attack the paper's robot 2, `robots[1]`.
pub fn table_robot(exp: &Experiment) -> anyhow::Result<String> {
    let index = exp.attack_targets().first().copied().unwrap_or(1);
    let robot = exp.robots.get(index).with_context(|| {
        format!("experiment {} has no robot 2 for the paper's tables", exp.experiment.name)
    })?;
    Ok(robot.name.clone())
}
