//! Running an experiment from a program of one's own: load an experiment file, override
//! fields, run it as `advswarm run` does (the launcher in this process, the simulator, agents
//! and attacker as child processes of the `advswarm` executable: [`crate::run::child_executable`]),
//! and read back what it came to as types, without parsing a file.
//!
//! ```no_run
//! use advswarm_lab::runner::Runner;
//!
//! # fn main() -> anyhow::Result<()> {
//! let finished = Runner::from_file("configs/paper/exp01.toml")?
//!     .set("experiment.ticks", 300)?
//!     .set("perception.source", "oracle")?
//!     .seed(7)
//!     .run()?;
//! assert!(finished.outcome().is_completed());
//! let pair = finished.summary.formation.pair_of("r2").expect("r2 against r1");
//! println!("RMS formation error of r2: {:?} m", pair.estimate.rms_m);
//! # Ok(())
//! # }
//! ```

use crate::run::{Executed, Launch, execute_as};
use advswarm_experiment::outcome::{Failure, Outcome};
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{self, LogRow};
use advswarm_experiment::summary::Summary;
use advswarm_experiment::{ClockKind, Experiment};
use anyhow::Context;
use std::path::{Path, PathBuf};

/// An experiment about to run: its file's table with the overrides applied, and how to run it.
#[derive(Debug, Clone)]
pub struct Runner {
    /// The experiment file as a TOML table, overrides applied.
    table: toml::Table,
    /// Where it was read from (named in errors).
    source: PathBuf,
    seed: Option<u64>,
    out: Option<PathBuf>,
    verbose: bool,
    record: bool,
}

impl Runner {
    /// Reads an experiment file. Nothing is validated yet: [`Runner::experiment`] and
    /// [`Runner::run`] check the file with its overrides, as `advswarm run` would.
    ///
    /// # Errors
    /// When the file cannot be read or is not TOML.
    pub fn from_file(path: impl AsRef<Path>) -> anyhow::Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::from_toml(&text, path)
    }

    /// An experiment from TOML text; `source` names it in errors.
    ///
    /// # Errors
    /// When the text is not TOML.
    pub fn from_toml(text: &str, source: impl Into<PathBuf>) -> anyhow::Result<Self> {
        let source = source.into();
        let table: toml::Table =
            text.parse().with_context(|| format!("invalid config {}", source.display()))?;
        Ok(Runner { table, source, seed: None, out: None, verbose: false, record: false })
    }

    /// Sets the field at a dotted path (`"experiment.ticks"`, `"attack.misclassification.p"`),
    /// creating the tables on the way. An array element is addressed by its index
    /// (`"robots.1.position"`); the index one past the end appends (`"robots.2"`, a table: a
    /// robot more).
    ///
    /// # Errors
    /// When a part of the path is a value, not a table (or an array without that index).
    pub fn set(mut self, path: &str, value: impl Into<toml::Value>) -> anyhow::Result<Self> {
        let parts: Vec<&str> = path.split('.').collect();
        anyhow::ensure!(parts.iter().all(|p| !p.is_empty()), "{path:?}: an empty field name");
        let mut root = toml::Value::Table(std::mem::take(&mut self.table));
        let set = set_at(&mut root, &parts, path, value.into());
        if let toml::Value::Table(t) = root {
            self.table = t;
        }
        set.map(|()| self)
    }

    /// The run's seed, overriding `experiment.seed` (`advswarm run --seed`).
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = Some(seed);
        self
    }

    /// Lockstep (bit-identical for a seed) or realtime (`experiment.clock`).
    pub fn clock(self, clock: ClockKind) -> anyhow::Result<Self> {
        let name = match clock {
            ClockKind::Lockstep => "lockstep",
            ClockKind::Realtime => "realtime",
        };
        self.set("experiment.clock", name)
    }

    /// The output directory (default: `out/<experiment name>`, as `advswarm run`). Existing run
    /// files in it are replaced.
    pub fn out(mut self, dir: impl Into<PathBuf>) -> Self {
        self.out = Some(dir.into());
        self
    }

    /// Prints the banner, the progress and the headline, as `advswarm run` does (default: only
    /// failures).
    pub fn verbose(mut self) -> Self {
        self.verbose = true;
        self
    }

    /// Records every sample of the run into `run.mcap` (`advswarm run --record`).
    pub fn record(mut self) -> Self {
        self.record = true;
        self
    }

    /// The experiment file as it will run, overrides applied.
    pub fn toml(&self) -> String {
        self.table.to_string()
    }

    /// The validated plan of the run, as every process will load it: an error names the field.
    ///
    /// # Errors
    /// When the experiment with its overrides does not validate.
    pub fn experiment(&self) -> anyhow::Result<Experiment> {
        let config = advswarm_experiment::config::parse_toml(&self.toml()).with_context(|| {
            format!("invalid config {} (with overrides)", self.source.display())
        })?;
        let exp = Experiment::from_config(config)?;
        Ok(match self.seed {
            Some(seed) => exp.with_seed(seed),
            None => exp,
        })
    }

    /// Runs the experiment to its end on a runtime of its own, as `advswarm run` does.
    ///
    /// # Errors
    /// When the experiment does not validate or the launcher cannot start it. A run that
    /// started and failed is no error: its [`Finished::outcome`] says what went wrong.
    pub fn run(&self) -> anyhow::Result<Finished> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .context("cannot start the async runtime")?;
        runtime.block_on(self.run_async())
    }

    /// Starts [`Runner::run`] on a thread of its own and returns at once: a test can watch the
    /// run's files, inject faults into its processes (`advswarm_testkit`) and then
    /// [`Running::wait`] for it.
    ///
    /// # Errors
    /// When the experiment does not validate (a launch that fails later is [`Running::wait`]'s).
    pub fn spawn(&self) -> anyhow::Result<Running> {
        let exp = self.experiment()?;
        let mut runner = self.clone();
        let out = runner.out.get_or_insert_with(|| Path::new("out").join(&exp.experiment.name));
        let dir = RunDir::new(out.clone());
        // The children die with the thread that spawned them: this one, until the run ends.
        let thread = std::thread::Builder::new()
            .name("advswarm-launcher".into())
            .spawn(move || runner.run())
            .context("cannot start the launcher's thread")?;
        Ok(Running { dir, thread })
    }

    /// [`Runner::run`] on the caller's tokio runtime. Children are tied to the thread that
    /// spawned them (they die with it): await this on a thread that lives as long as the run.
    ///
    /// # Errors
    /// As [`Runner::run`].
    pub async fn run_async(&self) -> anyhow::Result<Finished> {
        let exp = self.experiment()?;
        let out = self.out.clone().unwrap_or_else(|| Path::new("out").join(&exp.experiment.name));
        std::fs::create_dir_all(&out)
            .with_context(|| format!("cannot create output directory {}", out.display()))?;
        // The processes read the file: the overrides go into a file of their own, which the
        // launcher copies into the run directory before anything starts.
        let file = tempfile::Builder::new()
            .prefix(".experiment-")
            .suffix(".toml")
            .tempfile_in(&out)
            .with_context(|| format!("cannot write into {}", out.display()))?;
        std::fs::write(file.path(), self.toml())
            .with_context(|| format!("cannot write {}", file.path().display()))?;
        let executed = execute_as(
            file.path(),
            self.seed,
            Some(out.clone()),
            self.verbose,
            Launch::Simulate,
            self.record,
        )
        .await?;
        drop(file);
        Finished::read(&out, executed)
    }
}

/// Sets `parts` below `at` to `value`; `path` (the whole dotted path) names the field in errors.
fn set_at(
    at: &mut toml::Value,
    parts: &[&str],
    path: &str,
    value: toml::Value,
) -> anyhow::Result<()> {
    let Some((first, rest)) = parts.split_first() else {
        *at = value;
        return Ok(());
    };
    let next = match at {
        toml::Value::Table(t) if rest.is_empty() => {
            t.insert((*first).to_owned(), value);
            return Ok(());
        }
        toml::Value::Table(t) => {
            t.entry((*first).to_owned()).or_insert_with(|| toml::Table::new().into())
        }
        toml::Value::Array(items) => {
            let len = items.len();
            let index = first.parse::<usize>().ok().filter(|&i| i <= len);
            let index = index
                .with_context(|| format!("{path}: {first:?} is no index of an array of {len}"))?;
            if index == len {
                // One past the end appends: a robot more.
                items.push(toml::Table::new().into());
            }
            &mut items[index]
        }
        _ => anyhow::bail!("{path}: a value where {first:?} was to be, not a table"),
    };
    set_at(next, rest, path, value)
}

/// A run started by [`Runner::spawn`].
#[derive(Debug)]
pub struct Running {
    dir: RunDir,
    thread: std::thread::JoinHandle<anyhow::Result<Finished>>,
}

impl Running {
    /// Its directory, which the processes fill as the run goes.
    pub fn dir(&self) -> &RunDir {
        &self.dir
    }

    /// Waits for the run's end.
    ///
    /// # Errors
    /// As [`Runner::run`], or when the launcher's thread panicked.
    pub fn wait(self) -> anyhow::Result<Finished> {
        self.thread.join().map_err(|_| anyhow::anyhow!("the launcher's thread panicked"))?
    }
}

/// What a finished run came to, read back from its directory.
#[derive(Debug, Clone)]
pub struct Finished {
    /// Its directory (every file a run writes: [`RunDir`]).
    pub dir: RunDir,
    /// `summary.json`: the report's numbers and the launcher's verdict (`summary.run`).
    pub summary: Summary,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
    completed: bool,
}

impl Finished {
    /// The run in `out`, as `advswarm run` left it.
    fn read(out: &Path, executed: Executed) -> anyhow::Result<Self> {
        let dir = RunDir::new(out);
        let summary = dir.read_summary()?;
        Ok(Finished { dir, summary, wall_s: executed.wall_s, completed: executed.completed })
    }

    /// Whether every process did its part up to the stop tick.
    pub fn completed(&self) -> bool {
        self.completed
    }

    /// How the run ended: completed, or the first failure (see [`Finished::failures`]).
    pub fn outcome(&self) -> &Outcome {
        &self.summary.run.outcome
    }

    /// Every process that did not do its part, in the order they were found.
    pub fn failures(&self) -> &[Failure] {
        &self.summary.run.failures
    }

    /// The joined log (`log.csv`): every robot's rows with the truth beside them, by tick.
    ///
    /// # Errors
    /// When the log cannot be read.
    pub fn log(&self) -> anyhow::Result<Vec<LogRow>> {
        runlog::read_rows(&self.dir.log_csv())
    }

    /// Robot `robot`'s rows of the joined log, by tick.
    ///
    /// # Errors
    /// When the log cannot be read.
    pub fn log_of(&self, robot: &str) -> anyhow::Result<Vec<LogRow>> {
        Ok(self.log()?.into_iter().filter(|r| r.robot == robot).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exp01() -> Runner {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/paper/exp01.toml");
        Runner::from_file(path).unwrap()
    }

    #[test]
    fn overrides_reach_the_validated_plan_and_bad_ones_name_their_field() {
        let r = exp01().set("experiment.ticks", 123).unwrap().seed(9);
        let exp = r.experiment().unwrap();
        assert_eq!((exp.experiment.ticks, exp.experiment.seed), (123, 9));
        let r = exp01().set("robots.1.position", toml::Value::try_from([1.0, 2.0, 0.7]).unwrap());
        assert_eq!(r.unwrap().experiment().unwrap().robots[1].position, [1.0, 2.0, 0.7]);
        let err = exp01().set("experiment.ticks", -5).unwrap().experiment().unwrap_err();
        assert!(format!("{err:#}").contains("experiment.ticks"), "{err:#}");
        let err = exp01().set("experiment.ticks.x", 1).unwrap_err();
        assert!(err.to_string().contains("not a table"), "{err}");
        assert!(exp01().set("robots.9.position", 1).is_err());
        let err = Runner::from_toml("ticks = ", "broken.toml").unwrap_err();
        assert!(format!("{err:#}").contains("broken.toml"), "{err:#}");
        assert!(Runner::from_file("/nonexistent/exp.toml").is_err());
        assert!(exp01().set("", 1).is_err() && exp01().set("experiment..ticks", 1).is_err());
        let third: toml::Table =
            toml::from_str("name = \"r3\"\nposition = [1.3, -3.2, 0.7]").unwrap();
        let three = exp01()
            .set("robots.2", third)
            .unwrap()
            .set("robots.2.offset", toml::Value::try_from([0.9, 0.0]).unwrap());
        let three = three.unwrap().set(
            "topology.adjacency",
            toml::Value::try_from([[0, 1, 1], [1, 0, 1], [1, 1, 0]]).unwrap(),
        );
        let exp = three.unwrap().experiment().unwrap();
        assert_eq!(exp.robots.len(), 3);
        assert_eq!(exp.robots[2].offset, [0.9, 0.0]);
        assert!(
            exp01().clock(ClockKind::Realtime).unwrap().toml().contains("clock = \"realtime\"")
        );
    }
}
