//! The resolved medium: for each tick and directed link, its [`LinkParams`].

use super::{LinkOverride, LinkSettings, LinksSection};
use advswarm_sim::medium::LinkParams;
use anyhow::{Context, bail, ensure};

/// One side of a `between`: every robot, or a set of robots (config indices, sorted).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkEnd {
    /// `*`.
    Every,
    /// A robot, or a group's robots.
    Robots(Vec<usize>),
}

impl LinkEnd {
    fn contains(&self, i: usize) -> bool {
        match self {
            LinkEnd::Every => true,
            LinkEnd::Robots(r) => r.binary_search(&i).is_ok(),
        }
    }
}

/// An override, resolved: the links from `from` to `to` get `settings`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkRule {
    /// The senders.
    pub from: LinkEnd,
    /// The receivers.
    pub to: LinkEnd,
    /// What the rule sets.
    pub settings: LinkSettings,
}

#[derive(Debug, Clone, PartialEq)]
struct Segment {
    from_tick: u64,
    defaults: LinkParams,
    rules: Vec<LinkRule>,
}

/// `[network.links]` resolved against the robots and the clock: the model of every directed
/// link at every tick (of the tick its message was sent).
#[derive(Debug, Clone, PartialEq)]
pub struct LinkPlan {
    seed: Option<u64>,
    segments: Vec<Segment>,
}

impl LinkPlan {
    /// Resolves the section for `robots` (names in config order) and ticks of `tick_s`. Every
    /// error names its field (`network.links.link[2].between`, `network.links.schedule[0].loss`).
    ///
    /// # Errors
    /// A robot or group that does not exist, a group named like a robot, a `between` that is
    /// not `A->B` or `A<->B`, a value out of range, a schedule that is not sorted or gives both
    /// or neither of `from_tick` and `from_s`.
    pub fn resolve(s: &LinksSection, robots: &[String], tick_s: f64) -> anyhow::Result<LinkPlan> {
        let groups = resolve_groups(s, robots)?;
        let end = |name: &str| -> Option<LinkEnd> {
            let name = name.trim();
            if name == "*" {
                return Some(LinkEnd::Every);
            }
            if let Some(i) = robots.iter().position(|r| r == name) {
                return Some(LinkEnd::Robots(vec![i]));
            }
            groups.iter().find(|(g, _)| g == name).map(|(_, m)| LinkEnd::Robots(m.clone()))
        };
        let rules = |overrides: &[LinkOverride], at: &str| -> anyhow::Result<Vec<LinkRule>> {
            let mut out = Vec::new();
            for (i, o) in overrides.iter().enumerate() {
                let field = format!("{at}.link[{i}]");
                let (a, b, both) = if let Some((a, b)) = o.between.split_once("<->") {
                    (a, b, true)
                } else if let Some((a, b)) = o.between.split_once("->") {
                    (a, b, false)
                } else {
                    bail!("{field}.between = {:?}: write A->B or A<->B", o.between);
                };
                let side = |x: &str| {
                    end(x).with_context(|| {
                        format!(
                            "{field}.between = {:?}: {:?} is no robot, group or *",
                            o.between,
                            x.trim()
                        )
                    })
                };
                let (from, to) = (side(a)?, side(b)?);
                let settings = o.settings();
                check(&settings, &field)?;
                if both {
                    out.push(LinkRule { from: to.clone(), to: from.clone(), settings });
                }
                out.push(LinkRule { from, to, settings });
            }
            Ok(out)
        };
        let base = s.settings();
        check(&base, "network.links")?;
        let mut segments = vec![Segment {
            from_tick: 0,
            defaults: base.params(),
            rules: rules(&s.link, "network.links")?,
        }];
        for (i, sw) in s.schedule.iter().enumerate() {
            let at = format!("network.links.schedule[{i}]");
            let from_tick = match (sw.from_tick, sw.from_s) {
                (Some(k), None) => k,
                (None, Some(t)) => {
                    ensure!(
                        t.is_finite() && t >= 0.0,
                        "{at}.from_s = {t}: must be finite and >= 0"
                    );
                    (t / tick_s).round() as u64
                }
                _ => bail!("{at}: give exactly one of from_tick and from_s"),
            };
            let previous = segments.last().map_or(0, |s| s.from_tick);
            ensure!(
                from_tick > previous || (from_tick == 0 && i == 0),
                "{at}: starts at tick {from_tick}, not after the entry before (tick {previous}); \
                 the schedule must be sorted"
            );
            let settings = sw.settings();
            check(&settings, &at)?;
            let segment =
                Segment { from_tick, defaults: settings.params(), rules: rules(&sw.link, &at)? };
            if from_tick == 0 {
                segments[0] = segment;
            } else {
                segments.push(segment);
            }
        }
        Ok(LinkPlan { seed: s.seed, segments })
    }

    /// A medium that changes nothing (every link perfect at every tick), for a run with faults
    /// and no `[network.links]`.
    pub fn perfect() -> LinkPlan {
        LinkPlan {
            seed: None,
            segments: vec![Segment {
                from_tick: 0,
                defaults: LinkParams::default(),
                rules: Vec::new(),
            }],
        }
    }

    /// The seed of the medium's draws in a run seeded `run_seed`.
    pub fn seed(&self, run_seed: u64) -> u64 {
        self.seed.unwrap_or(run_seed)
    }

    /// The parameters of the link from robot `from` to robot `to` for a message sent at tick k.
    pub fn params(&self, k: u64, from: usize, to: usize) -> LinkParams {
        let at = self.segments.partition_point(|s| s.from_tick <= k).saturating_sub(1);
        let segment = &self.segments[at];
        let mut p = segment.defaults;
        for rule in &segment.rules {
            if rule.from.contains(from) && rule.to.contains(to) {
                rule.settings.apply(&mut p);
            }
        }
        p
    }

    /// The ticks at which the model changes (the first is 0).
    pub fn switch_ticks(&self) -> Vec<u64> {
        self.segments.iter().map(|s| s.from_tick).collect()
    }

    /// Every parameter set some link has at some tick, of `n` robots.
    fn all_params(&self, n: usize) -> impl Iterator<Item = LinkParams> + '_ {
        self.segments.iter().flat_map(move |s| {
            (0..n).flat_map(move |from| {
                (0..n)
                    .filter(move |&to| to != from)
                    .map(move |to| self.params(s.from_tick, from, to))
            })
        })
    }

    /// The longest delay any message of `n` robots can have, s.
    pub fn max_delay_s(&self, n: usize) -> f64 {
        self.all_params(n).map(|p| p.max_delay_s()).fold(0.0, f64::max)
    }

    /// Whether some link has a range law, which needs the robots' true positions.
    pub fn needs_positions(&self) -> bool {
        let ranged = |s: &LinkSettings| s.range.is_some();
        self.segments
            .iter()
            .any(|s| s.defaults.range.is_some() || s.rules.iter().any(|r| ranged(&r.settings)))
    }
}

/// Each field of a table checked, named under `at`.
fn check(settings: &LinkSettings, at: &str) -> anyhow::Result<()> {
    settings.params().validate().map_err(|e| anyhow::anyhow!("{at}.{e}"))
}

/// The groups as sorted robot indices, every name checked.
fn resolve_groups(
    s: &LinksSection,
    robots: &[String],
) -> anyhow::Result<Vec<(String, Vec<usize>)>> {
    let mut out = Vec::new();
    for (name, members) in &s.groups {
        let field = format!("network.links.groups.{name}");
        ensure!(
            !robots.contains(name) && name != "*",
            "{field}: a group may not be named like a robot or *"
        );
        ensure!(!members.is_empty(), "{field}: a group needs at least one robot");
        let mut idx = Vec::new();
        for m in members {
            let i = robots
                .iter()
                .position(|r| r == m)
                .with_context(|| format!("{field}: {m:?} is no robot of the experiment"))?;
            idx.push(i);
        }
        idx.sort_unstable();
        idx.dedup();
        out.push((name.clone(), idx));
    }
    Ok(out)
}
