//! Network lab: each robot's agent in its own network namespace (a "host"), Zenoh routers in
//! namespaces of their own ("router hosts"), joined by veth pairs along a tree, with links that
//! can be set down and up (partitions), random loss (nftables) and, through the userspace delay
//! proxy in `proxy`, delay and jitter (this kernel has no netem).
//!
//! Addressing: link L gets the /30 at 10.201.0.0 + 4L; its first end (the router that declares
//! it, or the router of a host link) is .1, the other .2. Interfaces are named `v<L>` at both
//! ends, created directly inside the namespaces, so nothing appears in the root namespace.
//! Routing is static: a node with one link (every host) sends all of 10.201.0.0/16 to its
//! neighbour; a router gets one route per link it is not on, via the neighbour toward it.
//! Linux drops the routes through an interface when it goes down, so `set_link` puts them back
//! when it comes up.

// The launcher (`advswarm run`) uses the parts the CLI does not.

pub mod cli;
pub mod proxy;
#[cfg(test)]
mod tests;

pub use advswarm_experiment::netlab::LabSpec;

use advswarm_bus::netns as ns;
use anyhow::{Context, bail};
use std::net::Ipv4Addr;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

/// First address of the lab's links.
const BASE: u32 = u32::from_be_bytes([10, 201, 0, 0]);

/// One veth link between two nodes (routers or hosts), by name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Link {
    /// First end: the declaring router, or the router of a host link.
    pub a: String,
    /// Second end.
    pub b: String,
    /// Whether both ends are up.
    pub up: bool,
}

/// A router or host and its namespace.
#[derive(Debug, Clone)]
struct Node {
    name: String,
    ns: String,
    router: bool,
    /// Indices of its links.
    links: Vec<usize>,
}

/// A static route in one node's namespace.
#[derive(Debug, Clone)]
struct Route {
    node: usize,
    dest: String,
    via: Ipv4Addr,
    link: usize,
}

/// A built lab: everything it created. Dropping it tears it all down (best effort, logged);
/// `teardown` does the same and reports errors; `persist` leaves it up for `netlab down`.
#[derive(Debug)]
pub struct Lab {
    tag: String,
    spec: LabSpec,
    nodes: Vec<Node>,
    links: Vec<Link>,
    /// Node indices of each link's ends (a, b).
    ends: Vec<(usize, usize)>,
    routes: Vec<Route>,
    /// Namespaces created so far, in order.
    created: Vec<String>,
    marker_written: bool,
    /// Torn down or persisted: Drop has nothing left to do.
    done: bool,
}

impl Lab {
    /// Checks we are root and `ip netns` works (by adding and deleting a probe namespace); the
    /// error says "network namespaces unavailable: …, run as root with iproute2".
    pub fn preflight() -> anyhow::Result<()> {
        let fail = |why: String| {
            anyhow::anyhow!("network namespaces unavailable: {why}; run as root with iproute2")
        };
        // SAFETY: geteuid has no preconditions.
        let euid = unsafe { libc::geteuid() };
        if euid != 0 {
            return Err(fail(format!("effective uid is {euid}, not 0")));
        }
        static PROBE: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = PROBE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let probe = format!("advswarm-probe-{}-{n}", std::process::id());
        ns::ip(&["netns", "add", &probe]).map_err(|e| fail(format!("{e:#}")))?;
        ns::delete_netns(&probe).map_err(|e| fail(format!("{e:#}")))
    }

    /// A fresh tag: 6 hex digits from this process's pid, a counter and the clock, so that
    /// concurrent labs (tests, runs) do not collide.
    pub fn new_tag() -> String {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let mix = std::process::id().wrapping_mul(2_654_435_761) ^ n.wrapping_mul(40_503) ^ nanos;
        format!("{:06x}", mix & 0xff_ffff)
    }

    /// The lab's nodes, links and routes, without creating anything.
    fn plan(spec: &LabSpec, tag: &str) -> anyhow::Result<Lab> {
        spec.validate()?;
        if tag.is_empty()
            || tag.len() > 8
            || !tag.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
        {
            bail!("netlab: tag {tag:?} must be 1 to 8 lowercase letters or digits");
        }
        let mut nodes: Vec<Node> = spec
            .routers
            .iter()
            .map(|r| (r.name.clone(), true))
            .chain(spec.hosts.iter().map(|h| (h.name.clone(), false)))
            .map(|(name, router)| Node { ns: format!("{tag}-{name}"), name, router, links: vec![] })
            .collect();
        let index = |name: &str| nodes.iter().position(|n| n.name == name);
        let mut ends = Vec::new();
        for (a, b) in spec.router_links() {
            ends.push((index(&a), index(&b)));
        }
        for h in &spec.hosts {
            ends.push((index(&h.router), index(&h.name)));
        }
        let ends: Vec<(usize, usize)> = ends
            .into_iter()
            .map(|(a, b)| a.zip(b))
            .collect::<Option<_>>()
            .context("netlab: a link names a node that is not there")?;
        for (l, &(a, b)) in ends.iter().enumerate() {
            nodes[a].links.push(l);
            nodes[b].links.push(l);
        }
        let links = ends
            .iter()
            .map(|&(a, b)| Link { a: nodes[a].name.clone(), b: nodes[b].name.clone(), up: true })
            .collect();
        let mut lab = Lab {
            tag: tag.to_owned(),
            spec: spec.clone(),
            nodes,
            links,
            ends,
            routes: Vec::new(),
            created: Vec::new(),
            marker_written: false,
            done: false,
        };
        lab.routes = lab.plan_routes();
        Ok(lab)
    }

    fn plan_routes(&self) -> Vec<Route> {
        let mut routes = Vec::new();
        for (x, node) in self.nodes.iter().enumerate() {
            if let [only] = node.links[..] {
                let via = self.addr(only, self.peer(only, x));
                routes.push(Route { node: x, dest: "10.201.0.0/16".into(), via, link: only });
                continue;
            }
            for (m, &(ma, _)) in self.ends.iter().enumerate() {
                if node.links.contains(&m) {
                    continue;
                }
                // The first hop toward either end of m is the same: the tree has one path.
                let Some(&first) = self.node_path(x, ma).first() else { continue };
                let via = self.addr(first, self.peer(first, x));
                routes.push(Route { node: x, dest: self.subnet(m), via, link: first });
            }
        }
        routes
    }

    /// Builds the lab: namespaces `<tag>-<name>`, veth links, addresses, forwarding in the
    /// routers, static routes, and loss rules when `loss_percent` > 0. A marker under
    /// /run/advswarm-netlab records this process as the owner first, so that `cleanup_stale`
    /// finds whatever a crash leaves; a failure half way removes what was made.
    pub fn build(spec: &LabSpec, tag: &str) -> anyhow::Result<Lab> {
        let started = Instant::now();
        let mut lab = Self::plan(spec, tag)?;
        // Before anything is created: a missing nft would fail only after the namespaces exist.
        if spec.loss_percent > 0.0 {
            ns::require_tool("nft", "nftables", "[netlab] loss_percent")?;
        }
        if ns::marker_path(tag).exists() {
            bail!("netlab: tag {tag} is in use ({} exists)", ns::marker_path(tag).display());
        }
        let all: Vec<String> = lab.nodes.iter().map(|n| n.ns.clone()).collect();
        ns::write_marker(tag, &ns::Marker::mine(all))?;
        lab.marker_written = true;
        // From here on an error drops `lab`, which deletes what it created.
        for i in 0..lab.nodes.len() {
            let name = lab.nodes[i].ns.clone();
            ns::ip(&["netns", "add", &name])?;
            lab.created.push(name.clone());
            ns::ip_in(&name, &["link", "set", "lo", "up"])?;
            if lab.nodes[i].router {
                ns::sysctl_in(&name, "net.ipv4.ip_forward=1")?;
            }
        }
        for l in 0..lab.links.len() {
            let (a, b) = lab.ends[l];
            let (ns_a, ns_b) = (lab.nodes[a].ns.as_str(), lab.nodes[b].ns.as_str());
            let dev = format!("v{l}");
            ns::ip(&[
                "link", "add", &dev, "netns", ns_a, "type", "veth", "peer", "name", &dev, "netns",
                ns_b,
            ])?;
            for (end, ns) in [(a, ns_a), (b, ns_b)] {
                let cidr = format!("{}/30", lab.addr(l, end));
                ns::ip_in(ns, &["addr", "add", &cidr, "dev", &dev])?;
                ns::ip_in(ns, &["link", "set", &dev, "up"])?;
            }
        }
        for r in &lab.routes {
            lab.apply_route(r)?;
        }
        if spec.loss_percent > 0.0 {
            lab.install_loss()?;
        }
        tracing::info!(
            "netlab {tag}: {} namespaces, {} links built in {:.0} ms",
            lab.nodes.len(),
            lab.links.len(),
            started.elapsed().as_secs_f64() * 1e3
        );
        Ok(lab)
    }

    fn apply_route(&self, r: &Route) -> anyhow::Result<()> {
        let via = r.via.to_string();
        let dev = format!("v{}", r.link);
        ns::ip_in(&self.nodes[r.node].ns, &["route", "replace", &r.dest, "via", &via, "dev", &dev])
            .map(drop)
    }

    /// One table per namespace, matching each of its link interfaces on the way in, before
    /// routing (prerouting at raw priority), so that forwarded and local packets both count.
    fn install_loss(&self) -> anyhow::Result<()> {
        // numgen over 10000 gives the percentage to 0.01.
        let threshold = (self.spec.loss_percent * 100.0).round() as u32;
        for node in &self.nodes {
            if node.links.is_empty() {
                continue;
            }
            let devs: Vec<String> = node.links.iter().map(|l| format!("\"v{l}\"")).collect();
            let ruleset = format!(
                "table inet advswarm_netlab {{\n  chain prerouting {{\n    \
                 type filter hook prerouting priority -300; policy accept;\n    \
                 iifname {{ {} }} meta l4proto {{ tcp, udp }} numgen random mod 10000 < {threshold} drop\n  \
                 }}\n}}\n",
                devs.join(", ")
            );
            ns::nft_in(&node.ns, &ruleset)?;
        }
        Ok(())
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &LabSpec {
        &self.spec
    }

    fn node(&self, name: &str) -> Option<usize> {
        self.nodes.iter().position(|n| n.name == name)
    }

    /// The other end of link `l` from node `x`.
    fn peer(&self, l: usize, x: usize) -> usize {
        let (a, b) = self.ends[l];
        if a == x { b } else { a }
    }

    /// Node `x`'s address on link `l` (`x` must be one of its ends).
    fn addr(&self, l: usize, x: usize) -> Ipv4Addr {
        let base = BASE + 4 * l as u32;
        Ipv4Addr::from(if self.ends[l].0 == x { base + 1 } else { base + 2 })
    }

    fn subnet(&self, l: usize) -> String {
        format!("{}/30", Ipv4Addr::from(BASE + 4 * l as u32))
    }

    /// The namespace of a router or host.
    pub fn netns(&self, node: &str) -> Option<&str> {
        self.node(node).map(|i| self.nodes[i].ns.as_str())
    }

    /// The router's address on its link toward `from` (a host or router directly attached).
    /// Every address a router of `spec` listens on (one per link), known before anything is
    /// built: the lab's routers' certificate must name them on a TLS bus.
    pub fn router_addresses(spec: &LabSpec) -> anyhow::Result<Vec<Ipv4Addr>> {
        let lab = Self::plan(spec, "plan")?;
        let mut out = Vec::new();
        for (x, node) in lab.nodes.iter().enumerate().filter(|(_, n)| n.router) {
            out.extend(node.links.iter().map(|&l| lab.addr(l, x)));
        }
        Ok(out)
    }

    /// The address by which node `from` reaches router `router`: the router's end of the link
    /// between them, or None when either is unknown or they share no link.
    pub fn router_ip(&self, router: &str, from: &str) -> Option<Ipv4Addr> {
        let (r, f) = (self.node(router)?, self.node(from)?);
        let l = *self.nodes[r].links.iter().find(|&&l| self.peer(l, r) == f)?;
        Some(self.addr(l, r))
    }

    #[cfg(test)] // the lab's tests look addresses up; the runtime wires them itself
    /// A host's address (a router's on its first link).
    pub fn ip(&self, node: &str) -> Option<Ipv4Addr> {
        let x = self.node(node)?;
        self.nodes[x].links.first().map(|&l| self.addr(l, x))
    }

    /// `ip netns exec <ns> PROGRAM`: add arguments, spawn. An unknown node gives a command that
    /// fails when run (no such namespace).
    pub fn command(&self, node: &str, program: &Path) -> Command {
        let ns = self.netns(node).map_or_else(|| format!("{}-{node}", self.tag), str::to_owned);
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", &ns]).arg(program);
        cmd
    }

    /// `advswarm delay-proxy` in a router's namespace with the lab's delay and jitter: put it
    /// between a router's Zenoh listener (`upstream`) and the address hosts connect to (`listen`).
    pub fn delay_proxy_command(
        &self,
        router: &str,
        exe: &Path,
        listen: std::net::SocketAddr,
        upstream: std::net::SocketAddr,
        seed: u64,
    ) -> Command {
        let mut cmd = self.command(router, exe);
        cmd.arg("delay-proxy")
            .args(["--listen", &listen.to_string(), "--upstream", &upstream.to_string()])
            .args(["--delay-ms", &self.spec.delay_ms.to_string()])
            .args(["--jitter-ms", &self.spec.jitter_ms.to_string()])
            .args(["--seed", &seed.to_string()]);
        cmd
    }

    /// The links, by index.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// Link indices along the path from node `x` to node `y` (BFS; the graph is a tree).
    fn node_path(&self, x: usize, y: usize) -> Vec<usize> {
        // via[n] = the link we reached n through.
        let mut via: Vec<Option<usize>> = vec![None; self.nodes.len()];
        let mut seen = vec![false; self.nodes.len()];
        let mut queue = std::collections::VecDeque::from([x]);
        seen[x] = true;
        while let Some(n) = queue.pop_front() {
            if n == y {
                break;
            }
            for &l in &self.nodes[n].links {
                let p = self.peer(l, n);
                if !seen[p] {
                    seen[p] = true;
                    via[p] = Some(l);
                    queue.push_back(p);
                }
            }
        }
        let mut path = Vec::new();
        let mut n = y;
        while let Some(l) = via[n] {
            path.push(l);
            n = self.peer(l, n);
        }
        path.reverse();
        path
    }

    /// Indices of the links on the unique path between two nodes (hosts or routers), from `a`
    /// to `b`; empty when they are the same node or either is unknown.
    pub fn path(&self, a: &str, b: &str) -> Vec<usize> {
        match (self.node(a), self.node(b)) {
            (Some(x), Some(y)) => self.node_path(x, y),
            _ => Vec::new(),
        }
    }

    /// Sets a link down or up at both ends (idempotent); coming up puts back the routes
    /// through it, which Linux dropped when it went down.
    pub fn set_link(&mut self, index: usize, up: bool) -> anyhow::Result<()> {
        let Some(&(a, b)) = self.ends.get(index) else {
            bail!("netlab: no link {index} (the lab has {})", self.links.len());
        };
        let dev = format!("v{index}");
        let state = if up { "up" } else { "down" };
        for x in [a, b] {
            ns::ip_in(&self.nodes[x].ns, &["link", "set", &dev, state])?;
        }
        if up {
            for r in self.routes.iter().filter(|r| r.link == index) {
                self.apply_route(r)?;
            }
        }
        self.links[index].up = up;
        Ok(())
    }

    /// Which links the given host pairs (robot names) need: a link is needed iff some pair's
    /// path crosses it. The launcher sets the others down. Unknown names need nothing.
    pub fn needed_links(&self, pairs: &[(String, String)]) -> Vec<bool> {
        let mut needed = vec![false; self.links.len()];
        for (a, b) in pairs {
            for l in self.path(a, b) {
                needed[l] = true;
            }
        }
        needed
    }

    /// Namespaces, addresses and links as JSON (what `advswarm netlab up` prints).
    pub fn describe(&self) -> serde_json::Value {
        let node_json = |n: &Node| {
            let x = self.node(&n.name).unwrap_or_default();
            serde_json::json!({
                "name": n.name,
                "netns": n.ns,
                "addresses": n.links.iter().map(|&l| self.addr(l, x).to_string()).collect::<Vec<_>>(),
            })
        };
        let mut hosts = Vec::new();
        for h in &self.spec.hosts {
            let Some(x) = self.node(&h.name) else { continue };
            let mut j = node_json(&self.nodes[x]);
            j["router"] = h.router.clone().into();
            j["router_ip"] = self.router_ip(&h.router, &h.name).map(|a| a.to_string()).into();
            hosts.push(j);
        }
        let links: Vec<_> = (0..self.links.len())
            .map(|l| {
                let (a, b) = self.ends[l];
                serde_json::json!({
                    "index": l, "interface": format!("v{l}"), "subnet": self.subnet(l),
                    "a": self.links[l].a, "a_ip": self.addr(l, a).to_string(),
                    "b": self.links[l].b, "b_ip": self.addr(l, b).to_string(),
                    "up": self.links[l].up,
                })
            })
            .collect();
        serde_json::json!({
            "tag": self.tag,
            "routers": self.nodes.iter().filter(|n| n.router).map(node_json).collect::<Vec<_>>(),
            "hosts": hosts,
            "links": links,
            "loss_percent": self.spec.loss_percent,
            "delay_ms": self.spec.delay_ms,
            "jitter_ms": self.spec.jitter_ms,
        })
    }

    /// Leaves the lab up after this process exits: its marker says `keep`, so `cleanup_stale`
    /// leaves it alone and only `advswarm netlab down --tag T` removes it.
    pub fn persist(mut self) -> anyhow::Result<()> {
        let mut marker = ns::Marker::mine(self.nodes.iter().map(|n| n.ns.clone()).collect());
        marker.keep = true;
        ns::write_marker(&self.tag, &marker)?;
        self.done = true;
        Ok(())
    }

    /// Deletes every namespace it created (their veths and rules go with them), then its marker.
    pub fn teardown(mut self) -> anyhow::Result<()> {
        self.teardown_inner()
    }

    fn teardown_inner(&mut self) -> anyhow::Result<()> {
        self.done = true;
        let started = Instant::now();
        let mut errors = Vec::new();
        while let Some(ns) = self.created.pop() {
            if let Err(e) = ns::delete_netns(&ns) {
                errors.push(format!("{e:#}"));
            }
        }
        if !errors.is_empty() {
            // Keep the marker: `cleanup_stale` retries once this process is gone.
            bail!("netlab {}: teardown left namespaces behind: {}", self.tag, errors.join("; "));
        }
        if self.marker_written {
            let path = ns::marker_path(&self.tag);
            match std::fs::remove_file(&path) {
                // `cleanup_stale` or `netlab down` got there first.
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    bail!("cannot remove {}: {e}", path.display())
                }
                _ => {}
            }
        }
        tracing::info!(
            "netlab {}: torn down in {:.0} ms",
            self.tag,
            started.elapsed().as_secs_f64() * 1e3
        );
        Ok(())
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if !self.done
            && let Err(e) = self.teardown_inner()
        {
            tracing::warn!("{e:#}");
        }
    }
}

/// Removes the labs whose owner process is gone (marker under /run/advswarm-netlab records the
/// pid and its start time), except those kept by `netlab up`; only namespaces a marker lists
/// and that carry its tag are touched. Returns the namespaces removed.
pub fn cleanup_stale() -> anyhow::Result<Vec<String>> {
    let mut removed = Vec::new();
    for tag in ns::marker_tags() {
        let marker = match ns::read_marker(&tag) {
            Ok(Some(m)) => m,
            Ok(None) => continue,
            Err(e) => {
                tracing::warn!("netlab cleanup: {e:#}");
                continue;
            }
        };
        if marker.keep || marker.owner_alive() {
            continue;
        }
        removed.extend(ns::remove_lab(&tag, &marker)?);
    }
    Ok(removed)
}

/// Removes a lab by tag, whoever owns it (`advswarm netlab down`). Returns the namespaces
/// removed; an unknown tag is an error.
pub fn remove(tag: &str) -> anyhow::Result<Vec<String>> {
    let marker = ns::read_marker(tag)?.with_context(|| {
        format!("no lab with tag {tag:?} (no {})", ns::marker_path(tag).display())
    })?;
    ns::remove_lab(tag, &marker)
}
