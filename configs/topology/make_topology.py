#!/usr/bin/env python3
"""Writes the topology lab's scenarios from configs/paper/exp01.toml (through
configs/scenarios/make_scenarios.py's builder; run again after editing exp01): N = 10, 50 and
100 drones on the oracle camera, in lockstep, holding a grid formation facing the landmark.

  ring{N}.toml        a ring: each drone hears the two next to it in the list
  geometric{N}.toml   a random geometric graph: drones at seeded random places, linked within R,
                      and [network.links] range = { disc_m = R } cuts a link whenever the two
                      drones are farther apart than R on their true positions
  switching{N}.toml   a fresh random connected graph every 5 s (its own seed)

Sweep one with `advswarm sweep configs/topology/ring10.toml --set network.links.loss=0,0.2,0.4
--seeds 3` (docs/topology.md).
"""
import math
import pathlib
import random
import sys

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "scenarios"))
import make_scenarios as ms  # noqa: E402

SPACING = 0.4  # m between grid places: the widest row stays within the cameras' view


def grid(n):
    """Formation places p*_i on a grid of ceil(sqrt(n)) columns, and starts 0.1-0.25 m off."""
    cols = math.ceil(math.sqrt(n))
    rng = random.Random(n)
    entries = []
    for i in range(n):
        r, c = divmod(i, cols)
        off = ((c - (cols - 1) / 2) * SPACING, -r * SPACING)
        d = (rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25))
        entries.append((f"r{i + 1}", (off[0] + d[0], off[1] - 4.0 + d[1]), off))
    return entries


def scattered(n, seed):
    """Seeded random places in a square of the grid's size (a random geometric layout)."""
    side = math.ceil(math.sqrt(n)) * SPACING
    rng = random.Random(seed)
    entries = []
    for i in range(n):
        off = (rng.uniform(-side / 2, side / 2), -rng.uniform(0, side))
        d = (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1))
        entries.append((f"r{i + 1}", (off[0] + d[0], off[1] - 4.0 + d[1]), off))
    return entries


def connected(n, edges):
    seen, stack = {0}, [0]
    while stack:
        i = stack.pop()
        for a, b in edges:
            for x, y in ((a, b), (b, a)):
                if x == i and y not in seen:
                    seen.add(y)
                    stack.append(y)
    return len(seen) == n


def disc_graph(entries, radius):
    pos = [e[1] for e in entries]
    edges = [
        (i, j)
        for i in range(len(pos))
        for j in range(i + 1, len(pos))
        if math.dist(pos[i], pos[j]) <= radius
    ]
    return edges


def lab_text(header, entries, topology, extra=""):
    text = ms.build(header, ms.robots(entries), topology, extra)
    if len(entries) >= 50:
        # Three agent processes instead of one per drone: on 2 cores three hosts beside the
        # simulator and the router ran N = 100 at 106 ticks/s, two at 97 (BENCHMARKS.md, "The
        # topology lab").
        per = f"robots_per_process = {-(-len(entries) // 3)}"
        text = text.replace("robots_per_process = 1 ", per.ljust(len("robots_per_process = 1 ")), 1)
    text = text.replace("detect_drones = true ", "detect_drones = false")
    text = text.replace("occlusion = true ", "occlusion = false")
    # An open bus: the lab's figures (ticks/s at N = 100, BENCHMARKS.md) are of the graph and the
    # hosting, measured without authentication; a run of them on an authenticated bus says
    # [security] mode = "usrpwd" (each robot then opens sessions of its own).
    old = 'mode = "usrpwd"            # "usrpwd" (the default)'
    assert text.count(old) == 1, old
    text = text.replace(old, 'mode = "none"              # "usrpwd" (the default)', 1)
    return text.replace("make_scenarios.py", "make_topology.py (through make_scenarios.py)", 1)


def ring(n):
    topology = "[topology]\n# Each drone hears the one before and after it in the list (and r1 and rN each other).\ngenerator = \"ring\"\n"
    return lab_text(ms.experiment(f"ring{n}", f"{n} drones on a ring", 1000), grid(n), topology)


def geometric(n):
    entries = scattered(n, seed=n + 7)
    radius = 1.0
    while not connected(n, disc_graph(entries, radius)):
        radius += 0.05
    edges = disc_graph(entries, radius)
    rows = [[0] * n for _ in range(n)]
    for i, j in edges:
        rows[i][j] = rows[j][i] = 1
    adjacency = ",\n  ".join("[" + ",".join(map(str, r)) + "]" for r in rows)
    topology = (
        "[topology]\n"
        f"# A random geometric graph: the pairs within R = {radius:.2f} m of each other at the\n"
        "# start (R grown from 1 m until the graph is connected).\n"
        f"adjacency = [\n  {adjacency},\n]\n"
    )
    links = (
        "\n# The medium between the drones: a link carries nothing while its two drones are more than\n"
        "# R apart on their true positions, whatever sigma(t) says.\n"
        "[network.links]\n"
        f"range = {{ disc_m = {radius:.2f} }}\n"
    )
    return lab_text(
        ms.experiment(f"geometric{n}", f"{n} drones on a random geometric graph, range {radius:.2f} m", 1000),
        entries,
        topology,
        links,
    )


def switching(n):
    topology = (
        "[topology]\n"
        "# A fresh random connected graph every 5 s: a random spanning tree plus each other pair\n"
        "# with edge_probability, from its own seed.\n"
        "generator = \"ring\"\n"
        f"random = {{ dwell_s = 5.0, edge_probability = {min(0.2, 3.0 / n):.3f}, weight = 1.0, seed = {n} }}\n"
    )
    return lab_text(
        ms.experiment(f"switching{n}", f"{n} drones, a random connected graph every 5 s", 1000),
        grid(n),
        topology,
    )


if __name__ == "__main__":
    for n in (10, 50, 100):
        for name, make in (("ring", ring), ("geometric", geometric), ("switching", switching)):
            (HERE / f"{name}{n}.toml").write_text(make(n))
            print(f"wrote {name}{n}.toml")
