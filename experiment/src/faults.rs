//! `[[faults]]`: faults of the robots and their network on a timed plan, as Jepsen's nemesis
//! schedules them, each from a tick (or time) for a number of ticks (or seconds):
//!
//! - `partition`: the robots split into groups that hear nothing of each other;
//! - `isolate`: one robot hears nobody and nobody hears it;
//! - `crash`: a robot's agent stops for good (no `for_*`): in lockstep it leaves at its tick,
//!   in realtime the launcher kills its process; its drone gets no more commands (the world
//!   holds the last for half a second, then flies the neutral rc, as it treats a silent agent
//!   in realtime);
//! - `pause`: a robot's agent stalls, then resumes: in lockstep it skips the window's ticks
//!   (nothing read, nothing published; its filter predicts across the gap on resuming), in
//!   realtime the launcher stops its process (SIGSTOP) and continues it (SIGCONT);
//! - `skew` (realtime): a robot's agent's clock is `offset_s` off: it stamps its states with
//!   it and judges everyone's stamps by it, so beyond the 5 s stamp window it and its
//!   neighbours refuse each other's states (counted `bad_stamp`);
//! - `restart_router`: with `[netlab]`, a lab router is killed and started again `for_s` later
//!   (the same as a `[[netlab.faults]]` entry).
//!
//! Partitions and isolations cut links in the medium between robots, on the tick the message
//! was sent; a crashed or paused robot sends nothing, and its neighbours, which know the plan,
//! do not wait for it in lockstep. So a run stays deterministic in lockstep. `graph.csv` names
//! the faults in force each tick and `plots/graph.png` shades them.
//!
//! ```toml
//! [[faults]]
//! kind = "partition"
//! groups = [["r1", "r2"], ["r3", "r4", "r5"]]   # robots in no group form one more
//! from_s = 8.0
//! for_s = 8.0
//!
//! [[faults]]
//! kind = "isolate"
//! robot = "r3"
//! from_tick = 600
//! for_ticks = 100
//!
//! [[faults]]
//! kind = "crash"
//! robot = "r4"
//! from_s = 20.0
//! ```

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};

/// One `[[faults]]` entry, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultSection {
    /// The robots split into groups that hear nothing of each other.
    Partition {
        /// The groups (robot names); the robots named in none form one more group.
        groups: Vec<Vec<String>>,
        /// First tick of the fault.
        from_tick: Option<u64>,
        /// First time of the fault, s (rounded to the nearest tick; exclusive with `from_tick`).
        from_s: Option<f64>,
        /// How many ticks it lasts.
        for_ticks: Option<u64>,
        /// How long it lasts, s (exclusive with `for_ticks`).
        for_s: Option<f64>,
    },
    /// One robot hears nobody and nobody hears it.
    Isolate {
        /// The robot.
        robot: String,
        /// First tick of the fault.
        from_tick: Option<u64>,
        /// First time of the fault, s (exclusive with `from_tick`).
        from_s: Option<f64>,
        /// How many ticks it lasts.
        for_ticks: Option<u64>,
        /// How long it lasts, s (exclusive with `for_ticks`).
        for_s: Option<f64>,
    },
    /// A robot's agent stops for good at the fault's first tick.
    Crash {
        /// The robot.
        robot: String,
        /// The first tick it does not run.
        from_tick: Option<u64>,
        /// The time of the crash, s (exclusive with `from_tick`).
        from_s: Option<f64>,
    },
    /// A robot's agent stalls for the window, then resumes.
    Pause {
        /// The robot.
        robot: String,
        /// First tick of the stall.
        from_tick: Option<u64>,
        /// First time of the stall, s (exclusive with `from_tick`).
        from_s: Option<f64>,
        /// How many ticks it lasts.
        for_ticks: Option<u64>,
        /// How long it lasts, s (exclusive with `for_ticks`).
        for_s: Option<f64>,
    },
    /// Realtime: a robot's agent's clock runs `offset_s` off the others' for the window.
    Skew {
        /// The robot.
        robot: String,
        /// The offset, s (positive: ahead); non-zero, at most a day either way.
        offset_s: f64,
        /// First tick of the skew.
        from_tick: Option<u64>,
        /// First time of the skew, s (exclusive with `from_tick`).
        from_s: Option<f64>,
        /// How many ticks it lasts.
        for_ticks: Option<u64>,
        /// How long it lasts, s (exclusive with `for_ticks`).
        for_s: Option<f64>,
    },
    /// With `[netlab]`: a lab router killed at the window's start and started again at its end.
    RestartRouter {
        /// The router (a `[netlab] routers` name).
        router: String,
        /// Tick of the kill.
        from_tick: Option<u64>,
        /// Time of the kill, s (exclusive with `from_tick`).
        from_s: Option<f64>,
        /// How many ticks it stays down.
        for_ticks: Option<u64>,
        /// How long it stays down, s (exclusive with `for_ticks`).
        for_s: Option<f64>,
    },
}

/// What a fault does.
#[derive(Debug, Clone, PartialEq)]
pub enum Cut {
    /// Cuts the links between groups: the group of each robot (config order).
    Partition(Vec<usize>),
    /// Cuts this robot from every other.
    Isolate(usize),
    /// This robot's agent is gone (to the end of the run).
    Crash(usize),
    /// This robot's agent stalls.
    Pause(usize),
    /// This robot's agent's clock is off by this many ns.
    Skew(usize, i64),
    /// This lab router is down.
    RestartRouter(String),
}

/// A fault resolved: what it cuts over ticks [from_tick, until_tick).
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// Its name in logs: `partition[0]`, `isolate[1]` (its index in `[[faults]]`).
    pub name: String,
    /// What it cuts.
    pub cut: Cut,
    /// First tick.
    pub from_tick: u64,
    /// First tick after it.
    pub until_tick: u64,
}

impl Fault {
    /// Whether the fault cuts the message robot `from` sent to robot `to` at tick k.
    pub fn cuts(&self, k: u64, from: usize, to: usize) -> bool {
        (self.from_tick..self.until_tick).contains(&k)
            && match &self.cut {
                Cut::Partition(group) => group[from] != group[to],
                Cut::Isolate(r) => from == *r || to == *r,
                Cut::Crash(_) | Cut::Pause(_) | Cut::Skew(..) | Cut::RestartRouter(_) => false,
            }
    }

    /// Whether it is in force at tick k.
    pub fn active_at(&self, k: u64) -> bool {
        (self.from_tick..self.until_tick).contains(&k)
    }

    /// Its window in run time, s: (start, end); the end of a crash is infinite.
    pub fn window_s(&self, tick_s: f64) -> (f64, f64) {
        let end = match self.until_tick {
            u64::MAX => f64::INFINITY,
            k => k as f64 * tick_s,
        };
        (self.from_tick as f64 * tick_s, end)
    }
}

/// Every fault of the run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultPlan {
    /// In `[[faults]]` order.
    pub faults: Vec<Fault>,
}

impl FaultPlan {
    /// Resolves the entries against the robots (names, config order) and the tick length.
    ///
    /// # Errors
    /// An unknown robot, a robot in two groups, fewer than two groups, a window that is not
    /// exactly one start and one length, an empty window, or faults that contradict: two
    /// partitions at once, one robot isolated twice at once. Each names `faults[i]`.
    pub fn resolve(
        entries: &[FaultSection],
        robots: &[String],
        tick_s: f64,
    ) -> anyhow::Result<Self> {
        let index = |name: &str, at: &str| {
            robots
                .iter()
                .position(|r| r == name)
                .with_context(|| format!("{at}: {name:?} is no robot of the experiment"))
        };
        let mut faults: Vec<Fault> = Vec::new();
        for (i, entry) in entries.iter().enumerate() {
            let at = format!("faults[{i}]");
            let (kind, cut, window) = match entry {
                FaultSection::Partition { groups, from_tick, from_s, for_ticks, for_s } => {
                    let mut group = vec![usize::MAX; robots.len()];
                    for (g, members) in groups.iter().enumerate() {
                        ensure!(!members.is_empty(), "{at}.groups[{g}]: an empty group");
                        for m in members {
                            let r = index(m, &format!("{at}.groups[{g}]"))?;
                            ensure!(group[r] == usize::MAX, "{at}.groups: {m} is in two groups");
                            group[r] = g;
                        }
                    }
                    // The robots named in no group are a group of their own.
                    let rest = groups.len();
                    let unnamed = group.iter().filter(|g| **g == usize::MAX).count();
                    group.iter_mut().filter(|g| **g == usize::MAX).for_each(|g| *g = rest);
                    let count = groups.len() + usize::from(unnamed > 0);
                    ensure!(count >= 2, "{at}.groups: a partition needs at least two groups");
                    ("partition", Cut::Partition(group), (*from_tick, *from_s, *for_ticks, *for_s))
                }
                FaultSection::Isolate { robot, from_tick, from_s, for_ticks, for_s } => {
                    let r = index(robot, &format!("{at}.robot"))?;
                    ("isolate", Cut::Isolate(r), (*from_tick, *from_s, *for_ticks, *for_s))
                }
                FaultSection::Crash { robot, from_tick, from_s } => {
                    let r = index(robot, &format!("{at}.robot"))?;
                    // Open-ended: a crashed agent does not come back (a pause does).
                    ("crash", Cut::Crash(r), (*from_tick, *from_s, Some(u64::MAX), None))
                }
                FaultSection::Pause { robot, from_tick, from_s, for_ticks, for_s } => {
                    let r = index(robot, &format!("{at}.robot"))?;
                    ("pause", Cut::Pause(r), (*from_tick, *from_s, *for_ticks, *for_s))
                }
                FaultSection::Skew { robot, offset_s, from_tick, from_s, for_ticks, for_s } => {
                    let r = index(robot, &format!("{at}.robot"))?;
                    ensure!(
                        offset_s.is_finite() && *offset_s != 0.0 && offset_s.abs() <= 86_400.0,
                        "{at}.offset_s = {offset_s}: must be non-zero, at most a day either way"
                    );
                    let offset = (offset_s * 1e9).round() as i64;
                    ("skew", Cut::Skew(r, offset), (*from_tick, *from_s, *for_ticks, *for_s))
                }
                FaultSection::RestartRouter { router, from_tick, from_s, for_ticks, for_s } => (
                    "restart_router",
                    Cut::RestartRouter(router.clone()),
                    (*from_tick, *from_s, *for_ticks, *for_s),
                ),
            };
            let (from_tick, until_tick) = window_ticks(window, tick_s, &at)?;
            let fault = Fault { name: format!("{kind}[{i}]"), cut, from_tick, until_tick };
            for other in &faults {
                let overlap =
                    fault.from_tick < other.until_tick && other.from_tick < fault.until_tick;
                let contradicts = match (&fault.cut, &other.cut) {
                    (Cut::Partition(_), Cut::Partition(_)) => true,
                    (Cut::Isolate(a), Cut::Isolate(b)) => a == b,
                    // An agent is crashed or paused once at a time.
                    (Cut::Crash(a) | Cut::Pause(a), Cut::Crash(b) | Cut::Pause(b)) => a == b,
                    (Cut::RestartRouter(a), Cut::RestartRouter(b)) => a == b,
                    (Cut::Skew(a, _), Cut::Skew(b, _)) => a == b,
                    _ => false,
                };
                if overlap && contradicts {
                    bail!(
                        "{at}: overlaps {} (ticks {}..{} and {}..{}) and contradicts it: one \
                         partition at a time, one isolation, crash, pause or skew of a robot \
                         at a time, one restart of a router",
                        other.name,
                        fault.from_tick,
                        fault.until_tick,
                        other.from_tick,
                        other.until_tick
                    );
                }
            }
            faults.push(fault);
        }
        Ok(FaultPlan { faults })
    }

    /// The first fault that cuts the message `from` sent to `to` at tick k.
    pub fn cutting(&self, k: u64, from: usize, to: usize) -> Option<&Fault> {
        self.faults.iter().find(|f| f.cuts(k, from, to))
    }

    /// The faults in force at tick k.
    pub fn active(&self, k: u64) -> impl Iterator<Item = &Fault> {
        self.faults.iter().filter(move |f| f.active_at(k))
    }

    /// Whether robot r's agent sends nothing at tick k: crashed (at or after its crash tick)
    /// or paused.
    pub fn silent(&self, k: u64, r: usize) -> bool {
        self.faults
            .iter()
            .any(|f| f.active_at(k) && matches!(f.cut, Cut::Crash(c) | Cut::Pause(c) if c == r))
    }

    /// How far robot r's agent's clock is off at tick k, ns (0 without a skew).
    pub fn skew_ns(&self, k: u64, r: usize) -> i64 {
        self.faults
            .iter()
            .filter(|f| f.active_at(k))
            .find_map(|f| match f.cut {
                Cut::Skew(s, offset) if s == r => Some(offset),
                _ => None,
            })
            .unwrap_or(0)
    }

    /// The tick robot r's agent crashes at, if it does.
    pub fn crash_tick(&self, r: usize) -> Option<u64> {
        self.faults.iter().find_map(|f| match f.cut {
            Cut::Crash(c) if c == r => Some(f.from_tick),
            _ => None,
        })
    }

    /// The faults that act on an agent's process (crash, pause), for the launcher.
    pub fn on_agents(&self) -> impl Iterator<Item = (&Fault, usize)> {
        self.faults.iter().filter_map(|f| match f.cut {
            Cut::Crash(r) | Cut::Pause(r) => Some((f, r)),
            _ => None,
        })
    }

    /// Whether there is no fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }
}

/// A window's first tick and the first tick after it.
fn window_ticks(
    (from_tick, from_s, for_ticks, for_s): (Option<u64>, Option<f64>, Option<u64>, Option<f64>),
    tick_s: f64,
    at: &str,
) -> anyhow::Result<(u64, u64)> {
    let ticks = |s: f64, field: &str| -> anyhow::Result<u64> {
        ensure!(s.is_finite() && s >= 0.0, "{at}.{field} = {s}: must be finite and >= 0");
        Ok((s / tick_s).round() as u64)
    };
    let from = match (from_tick, from_s) {
        (Some(k), None) => k,
        (None, Some(s)) => ticks(s, "from_s")?,
        _ => bail!("{at}: give exactly one of from_tick and from_s"),
    };
    let length = match (for_ticks, for_s) {
        (Some(k), None) => k,
        (None, Some(s)) => ticks(s, "for_s")?,
        _ => bail!("{at}: give exactly one of for_ticks and for_s"),
    };
    ensure!(length > 0, "{at}: the fault lasts no tick");
    Ok((from, from.saturating_add(length)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robots() -> Vec<String> {
        (1..=5).map(|i| format!("r{i}")).collect()
    }

    fn plan(text: &str) -> anyhow::Result<FaultPlan> {
        #[derive(Deserialize)]
        struct F {
            faults: Vec<FaultSection>,
        }
        let f: F = toml::from_str(text)?;
        FaultPlan::resolve(&f.faults, &robots(), 0.02)
    }

    #[test]
    fn partitions_and_isolations_cut_what_they_name_in_their_window() {
        let p = plan(
            "[[faults]]\nkind = \"partition\"\ngroups = [[\"r1\", \"r2\"], [\"r3\"]]\nfrom_s = 1.0\nfor_s = 1.0\n\
             [[faults]]\nkind = \"isolate\"\nrobot = \"r5\"\nfrom_tick = 75\nfor_ticks = 50\n",
        )
        .unwrap();
        assert_eq!((p.faults[0].from_tick, p.faults[0].until_tick), (50, 100));
        // r4 and r5, in no group, are a third group.
        assert!(p.cutting(60, 0, 2).is_some() && p.cutting(60, 2, 3).is_some());
        assert!(p.cutting(60, 0, 1).is_none() && p.cutting(60, 3, 4).is_none());
        assert!(p.cutting(49, 0, 2).is_none() && p.cutting(100, 0, 2).is_none(), "window ends");
        assert_eq!(p.cutting(80, 3, 4).map(|f| f.name.as_str()), Some("isolate[1]"));
        let names: Vec<&str> = p.active(80).map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["partition[0]", "isolate[1]"]);
    }

    #[test]
    fn a_crash_silences_its_robot_to_the_end_and_a_pause_for_its_window() {
        let p = plan(
            "[[faults]]\nkind = \"crash\"\nrobot = \"r2\"\nfrom_s = 2.0\n\
             [[faults]]\nkind = \"pause\"\nrobot = \"r4\"\nfrom_tick = 10\nfor_ticks = 5\n\
             [[faults]]\nkind = \"restart_router\"\nrouter = \"a\"\nfrom_s = 1.0\nfor_s = 0.5\n",
        )
        .unwrap();
        assert_eq!(p.crash_tick(1), Some(100));
        assert_eq!(p.crash_tick(3), None);
        assert!(!p.silent(99, 1) && p.silent(100, 1) && p.silent(u64::MAX - 1, 1));
        assert!(!p.silent(9, 3) && p.silent(10, 3) && p.silent(14, 3) && !p.silent(15, 3));
        // None of them cuts a link: a silent robot sends nothing to be cut.
        assert!((0..200).all(|k| p.cutting(k, 1, 0).is_none() && p.cutting(k, 3, 0).is_none()));
        let on_agents: Vec<(&str, usize)> =
            p.on_agents().map(|(f, r)| (f.name.as_str(), r)).collect();
        assert_eq!(on_agents, [("crash[0]", 1), ("pause[1]", 3)]);
        assert_eq!(p.faults[2].window_s(0.02), (1.0, 1.5));
        assert_eq!(p.faults[0].window_s(0.02).1, f64::INFINITY);
        let skew = plan(
            "[[faults]]\nkind = \"skew\"\nrobot = \"r1\"\noffset_s = -1.5\nfrom_tick = 5\nfor_ticks = 5\n",
        )
        .unwrap();
        assert_eq!(
            (skew.skew_ns(4, 0), skew.skew_ns(5, 0), skew.skew_ns(10, 0)),
            (0, -1_500_000_000, 0)
        );
        assert_eq!(skew.skew_ns(5, 1), 0);
        assert!(!skew.silent(5, 0), "a skewed agent still runs");
        for bad in ["0.0", "1e6", "nan"] {
            let text = format!(
                "[[faults]]\nkind = \"skew\"\nrobot = \"r1\"\noffset_s = {bad}\nfrom_tick = 5\nfor_ticks = 5\n"
            );
            let e = format!("{:#}", plan(&text).unwrap_err());
            assert!(e.contains("faults[0].offset_s"), "{bad}: {e}");
        }
        // A crash takes no length: it does not end.
        assert!(
            plan("[[faults]]\nkind = \"crash\"\nrobot = \"r2\"\nfrom_s = 2.0\nfor_s = 1.0\n")
                .is_err()
        );
    }

    #[test]
    fn bad_and_contradicting_faults_are_refused_naming_the_entry() {
        let refused = |text: &str, what: &str| {
            let e = format!("{:#}", plan(text).unwrap_err());
            assert!(e.contains(what), "{what} not in {e}");
        };
        refused(
            "[[faults]]\nkind = \"isolate\"\nrobot = \"r9\"\nfrom_tick = 1\nfor_ticks = 1",
            "faults[0].robot",
        );
        refused(
            "[[faults]]\nkind = \"partition\"\ngroups = [[\"r1\"], [\"r1\", \"r2\"]]\nfrom_tick = 1\nfor_ticks = 1",
            "r1 is in two groups",
        );
        refused(
            "[[faults]]\nkind = \"partition\"\ngroups = [[\"r1\", \"r2\", \"r3\", \"r4\", \"r5\"]]\nfrom_tick = 1\nfor_ticks = 1",
            "at least two groups",
        );
        refused(
            "[[faults]]\nkind = \"isolate\"\nrobot = \"r1\"\nfrom_tick = 1\nfrom_s = 1.0\nfor_ticks = 1",
            "faults[0]: give exactly one of from_tick",
        );
        refused(
            "[[faults]]\nkind = \"isolate\"\nrobot = \"r1\"\nfrom_tick = 1\nfor_ticks = 0",
            "lasts no tick",
        );
        refused(
            "[[faults]]\nkind = \"partition\"\ngroups = [[\"r1\"]]\nfrom_tick = 10\nfor_ticks = 20\n\
             [[faults]]\nkind = \"partition\"\ngroups = [[\"r2\"]]\nfrom_tick = 25\nfor_ticks = 20\n",
            "faults[1]: overlaps partition[0]",
        );
        refused(
            "[[faults]]\nkind = \"crash\"\nrobot = \"r3\"\nfrom_tick = 50\n\
             [[faults]]\nkind = \"pause\"\nrobot = \"r3\"\nfrom_tick = 60\nfor_ticks = 5\n",
            "faults[1]: overlaps crash[0]",
        );
        // An isolation inside a partition is no contradiction.
        assert!(plan(
            "[[faults]]\nkind = \"partition\"\ngroups = [[\"r1\"]]\nfrom_tick = 10\nfor_ticks = 20\n\
             [[faults]]\nkind = \"isolate\"\nrobot = \"r2\"\nfrom_tick = 15\nfor_ticks = 20\n"
        )
        .is_ok());
        let unknown = "[[faults]]\nkind = \"crash_the_moon\"\nfrom_tick = 1\nfor_ticks = 1";
        #[derive(Deserialize)]
        #[allow(dead_code)]
        struct F {
            faults: Vec<FaultSection>,
        }
        assert!(toml::from_str::<F>(unknown).is_err());
    }
}
