//! What a lab is made of: router hosts joined in a tree, robot hosts hanging off the routers,
//! and the impairments every link gets. Read from the `[netlab]` table of a TOML file (an
//! experiment file or a file holding only that table).

use advswarm_agent::range::Range;
use anyhow::Context;
use anyhow::{anyhow, bail};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Longest node name: namespaces are `<tag>-<name>` and stay readable in `ip netns list`.
pub const MAX_NAME_LEN: usize = 24;

/// A network lab: one namespace per router and per host, veth links between them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabSpec {
    /// Router hosts (each a namespace that forwards between its links). At least one; the
    /// router-to-router links must form a tree.
    pub routers: Vec<RouterSpec>,
    /// Robot hosts: one namespace per robot, each with a single link to its router.
    #[serde(default)]
    pub hosts: Vec<HostSpec>,
    /// Random drop of TCP and UDP packets on every link, at the receiving interface of each end
    /// (so per link and per direction; a path of k links delivers (1 - p)^k), 0..100 percent.
    #[serde(default)]
    pub loss_percent: f64,
    /// One-way delay per hop, ms, added by the delay proxies (`advswarm delay-proxy`) in front
    /// of the routers, not by the links themselves (this kernel has no netem).
    #[serde(default)]
    pub delay_ms: f64,
    /// Extra delay per chunk, uniform in 0..jitter, ms; the proxies keep byte order.
    #[serde(default)]
    pub jitter_ms: f64,
    /// Whether the launcher sets links down and up so that only the robot pairs adjacent in
    /// the topology σ(t) can talk (see `Lab::needed_links`). The lab itself ignores it.
    #[serde(default = "default_true")]
    pub follow_topology: bool,
    /// Router faults the launcher injects: the router process is killed (SIGKILL) at `at_s` and
    /// started again `down_s` later, on the same addresses.
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
}

/// One injected router fault (`[[netlab.faults]]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Run time of the kill, s.
    pub at_s: f64,
    /// The router (a `routers` name).
    pub router: String,
    /// How long it stays down, s.
    pub down_s: f64,
}

fn default_true() -> bool {
    true
}

/// One router host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RouterSpec {
    /// Name (letters, digits, `-`, `_`; unique among routers and hosts).
    pub name: String,
    /// Other routers this one has a veth link to. A link needs naming on one side only; naming
    /// it on both is the same link.
    #[serde(default)]
    pub links: Vec<String>,
}

/// One robot host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// The robot's name (as in the experiment's `[[robots]]`).
    pub name: String,
    /// The router it is linked to.
    pub router: String,
}

/// A name that fits in a namespace name and a Zenoh key segment.
fn check_name(what: &str, name: &str) -> anyhow::Result<()> {
    if name.is_empty() || name.len() > MAX_NAME_LEN {
        bail!("netlab: {what} name {name:?} must be 1 to {MAX_NAME_LEN} characters");
    }
    if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
        bail!("netlab: {what} name {name:?} may only hold letters, digits, '-' and '_'");
    }
    Ok(())
}

impl LabSpec {
    /// Parses the `[netlab]` table of a TOML document; other tables (an experiment's) are
    /// ignored, unknown keys inside `[netlab]` are errors.
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let mut doc: toml::Table = toml::from_str(text).context("netlab TOML")?;
        let table = doc.remove("netlab").ok_or_else(|| anyhow!("no [netlab] table in the file"))?;
        table.try_into().context("[netlab]")
    }

    /// The router-to-router links, each once, as (declaring router, other router), in
    /// declaration order. Assumes the names exist (see `validate`).
    pub fn router_links(&self) -> Vec<(String, String)> {
        let mut seen = BTreeSet::new();
        let mut out = Vec::new();
        for r in &self.routers {
            for other in &r.links {
                let key = if r.name <= *other {
                    (r.name.clone(), other.clone())
                } else {
                    (other.clone(), r.name.clone())
                };
                if seen.insert(key) {
                    out.push((r.name.clone(), other.clone()));
                }
            }
        }
        out
    }

    /// Checks names (unique, short, key-safe), references (every link and host names an
    /// existing router), the router graph (a tree: connected and without cycles, so that every
    /// pair of nodes has exactly one path) and the impairment ranges.
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.routers.is_empty() {
            bail!("netlab: at least one router is needed");
        }
        let mut names = BTreeSet::new();
        for (what, name) in self
            .routers
            .iter()
            .map(|r| ("router", &r.name))
            .chain(self.hosts.iter().map(|h| ("host", &h.name)))
        {
            check_name(what, name)?;
            if !names.insert(name.as_str()) {
                bail!("netlab: duplicate name {name:?} (router and host names share one space)");
            }
        }
        let routers: BTreeSet<&str> = self.routers.iter().map(|r| r.name.as_str()).collect();
        for r in &self.routers {
            for other in &r.links {
                if !routers.contains(other.as_str()) {
                    bail!("netlab: router {:?} links to unknown router {other:?}", r.name);
                }
                if *other == r.name {
                    bail!("netlab: router {:?} links to itself", r.name);
                }
            }
        }
        for h in &self.hosts {
            if !routers.contains(h.router.as_str()) {
                bail!("netlab: host {:?} is on unknown router {:?}", h.name, h.router);
            }
        }
        self.check_tree()?;
        let links = self.router_links().len() + self.hosts.len();
        // Each link takes a /30 of 10.201.0.0/16.
        if links > 16_384 {
            bail!("netlab: {links} links, at most 16384 fit in 10.201.0.0/16");
        }
        let range = |what: &str, v: f64, max: f64| {
            if !(0.0..=max).contains(&v) {
                bail!("netlab: {what} = {v} must be in 0..={max}");
            }
            Ok(())
        };
        range("loss_percent", self.loss_percent, 100.0)?;
        range("delay_ms", self.delay_ms, 60_000.0)?;
        range("jitter_ms", self.jitter_ms, 60_000.0)?;
        for (i, f) in self.faults.iter().enumerate() {
            if !self.routers.iter().any(|r| r.name == f.router) {
                bail!("netlab: faults[{i}]: no router named {:?}", f.router);
            }
            // Times of a run: at most a day, so that the launcher's Instant arithmetic holds.
            Range::duration_or_zero().check(format!("netlab.faults[{i}].at_s"), f.at_s)?;
            Range::duration_or_zero().check(format!("netlab.faults[{i}].down_s"), f.down_s)?;
        }
        Ok(())
    }

    /// Connected and acyclic: n routers, n - 1 distinct links, all reachable from the first.
    fn check_tree(&self) -> anyhow::Result<()> {
        let mut adj: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
        for r in &self.routers {
            adj.entry(&r.name).or_default();
        }
        let links = self.router_links();
        for (a, b) in &links {
            adj.entry(a).or_default().push(b);
            adj.entry(b).or_default().push(a);
        }
        let mut seen = BTreeSet::new();
        let mut stack = vec![self.routers[0].name.as_str()];
        while let Some(n) = stack.pop() {
            if seen.insert(n) {
                stack.extend(adj.get(n).into_iter().flatten().copied());
            }
        }
        if let Some(lone) = self.routers.iter().find(|r| !seen.contains(r.name.as_str())) {
            bail!(
                "netlab: the router links must connect every router; {:?} cannot reach {:?}",
                self.routers[0].name,
                lone.name
            );
        }
        if links.len() != self.routers.len() - 1 {
            bail!(
                "netlab: the router links form a cycle ({} links between {} routers; a tree has {})",
                links.len(),
                self.routers.len(),
                self.routers.len() - 1
            );
        }
        Ok(())
    }
}
