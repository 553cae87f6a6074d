//! `report.md`: the headline numbers in the style of the paper's Tables I–III, the team and
//! per-robot diagnostics, the figures and the run statistics.

use super::ReportInput;
use advswarm_experiment::stats::Guarantee;
use advswarm_experiment::stats::LinkStats;
use advswarm_experiment::summary::RobotSummary;
use advswarm_experiment::summary::Summary;
use advswarm_experiment::summary::pair_key;
use std::collections::BTreeMap;
use std::fmt::Write;

/// A table cell or a one-line text: no line breaks, '|' escaped.
pub(super) fn cell(s: &str) -> String {
    s.replace(['\r', '\n'], " ").replace('|', "\\|")
}

/// A number with `digits` decimals, or "—" without one.
fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:.digits$}"))
}

fn offset(v: Option<[f64; 2]>) -> String {
    v.map_or_else(|| "invalid".to_owned(), |[x, y]| format!("({x}, {y}) m"))
}

fn missed(r: &RobotSummary) -> String {
    match r.measurements.missed_rate {
        Some(rate) => {
            format!("{} / {} ({:.1} %)", r.measurements.missed, r.log.ticks_logged, 100.0 * rate)
        }
        None => "—".to_owned(),
    }
}

fn iteration(r: &RobotSummary) -> String {
    r.timing
        .iteration_us
        .map_or_else(|| "—".to_owned(), |s| format!("{:.1} ({:.1}–{:.1})", s.mean, s.min, s.max))
}

/// "complete", or "**partial**" with the ticks each log lacks.
fn coverage(s: &Summary) -> String {
    if !s.partial {
        return "complete".to_owned();
    }
    let what: Vec<String> = s
        .missing
        .iter()
        .map(|m| {
            let log = m.log.name();
            let ranges: Vec<String> = m
                .ranges
                .iter()
                .map(|[a, b]| if a == b { a.to_string() } else { format!("{a}–{b}") })
                .collect();
            // The ranges stop at a cap; say so when they do not cover every missing tick.
            let listed: u64 =
                m.ranges.iter().map(|[a, b]| b.saturating_sub(*a).saturating_add(1)).sum();
            let more = if listed < m.count { ", …" } else { "" };
            format!(
                "{} {log} lacks {} ticks ({}{more})",
                cell(&m.robot),
                m.count,
                ranges.join(", ")
            )
        })
        .collect();
    let what =
        if what.is_empty() { "the run did not complete".to_owned() } else { what.join("; ") };
    format!("**partial**: {what}; every metric is computed from the rows that exist")
}

/// The figures: file stem, title, the paper's panel.
const FIGURE_TITLES: [(&str, &str); 6] = [
    ("p_norm", "Peak-covariance stability ‖P_k‖₂ (cf. Fig. 5a)"),
    ("observability", "Observability degradation Tr(W_AD)/Tr(W_SD) (cf. Fig. 5b)"),
    ("positions", "Position trajectories x and y, truth and estimate (cf. Fig. 5c/5d)"),
    ("formation_error", "Formation error against the reference robot"),
    ("iteration_time", "Computation time per iteration"),
    ("topology", "Communication graph σ(t): agreement inside components, λ₂, edges"),
];

/// The communication-graph section: σ(t) segment by segment, whether each agent followed it,
/// and the network gaps and departures its links saw (from the agents' stats).
fn topology_section(md: &mut String, s: &Summary) {
    let Some(t) = &s.topology else { return };
    let _ = writeln!(md, "\n## Communication graph\n");
    let _ = writeln!(
        md,
        "| From tick | From t (s) | Edges | Components | λ₂ | Consensus inside components at segment end (m) |"
    );
    let _ = writeln!(md, "|---:|---:|---:|---:|---:|---:|");
    for seg in &t.segments {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.3} | {} |",
            seg.from_tick,
            num(seg.from_t_s, 2),
            seg.edges,
            seg.components,
            seg.lambda2,
            num(seg.component_consensus_end_m, 3)
        );
    }
    let _ = writeln!(
        md,
        "\n| Robot | Ticks on σ(t) | On another graph | Without a graph | Max switch lag (ticks) | \
         Neighbour-ticks slow / gone | Left / returned | Gaps > timeout (longest, s) |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|");
    let no_stats = LinkStats::default();
    for f in &t.per_robot {
        // An agent without a stats file (it died) shows zeros, as it counted nothing we know of.
        let links = s.run.stats.agents.get(&f.name).map_or(&no_stats, |a| &a.links);
        let count = |m: &BTreeMap<String, u64>| m.values().sum::<u64>();
        let gaps = &links.gaps;
        let longest = gaps
            .iter()
            .map(|g| g.duration_s)
            .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} / {} | {} / {} | {} ({}) |",
            cell(&f.name),
            f.on_schedule,
            f.off_schedule,
            f.without_graph,
            f.max_switch_lag_ticks.map_or_else(|| "—".into(), |v| v.to_string()),
            links.slow,
            links.gone,
            count(&links.left),
            count(&links.returned),
            gaps.len(),
            num(longest, 2),
        );
    }
}

/// With `[coordination] resilient`: W-MSR's trimming per robot, and whether each graph of σ(t)
/// gave its guarantee ((f+1, f+1)-robust).
fn resilient_section(md: &mut String, s: &Summary) {
    let agents = &s.run.stats.agents;
    let Some(first) = agents.values().find_map(|a| a.resilient.as_ref()) else { return };
    let _ = writeln!(md, "\n## Resilient consensus (W-MSR, f = {})\n", first.f);
    let _ = writeln!(md, "| Graph from tick | (f+1, f+1)-robust | A violating pair of sets |");
    let _ = writeln!(md, "|---:|---|---|");
    for g in &first.graphs {
        let witness = g.witness.as_ref().map_or_else(
            || "—".to_owned(),
            |[a, b]| format!("{{{}}} and {{{}}}", a.join(", "), b.join(", ")),
        );
        let verdict = match g.robust {
            Guarantee::Holds => "yes: the honest robots reach consensus whatever f robots send",
            Guarantee::Fails => "**no**: W-MSR trims, without the guarantee",
            Guarantee::Unchecked => "not checked (too many robots for the exhaustive check)",
        };
        let _ = writeln!(md, "| {} | {verdict} | {} |", g.from_tick, cell(&witness));
    }
    let _ = writeln!(md, "\n| Robot | Ticks with a value trimmed | Values trimmed (x and y) |");
    let _ = writeln!(md, "|---|---:|---:|");
    for (name, a) in agents {
        if let Some(r) = &a.resilient {
            let _ = writeln!(md, "| {} | {} | {} |", cell(name), r.ticks_trimmed, r.values_trimmed);
        }
    }
    md.push('\n');
}

/// Renders the report. Writing to a `String` cannot fail, hence the ignored results.
pub(super) fn render(input: &ReportInput, s: &Summary) -> String {
    let mut md = String::new();
    overview_section(&mut md, input, s);
    headline_section(&mut md, s);
    team_section(&mut md, s);
    diagnostics_section(&mut md, s);
    topology_section(&mut md, s);
    resilient_section(&mut md, s);
    super::alarms::section(&mut md, s);
    figures_section(&mut md);
    let _ = writeln!(md, "## Run statistics\n");
    let run = serde_json::to_string_pretty(&s.run).unwrap_or_else(|e| format!("\"{e}\""));
    let _ = writeln!(md, "```json\n{run}\n```");
    md
}

/// The reference robot's name as the tables show it ("—" without one).
fn reference_name(s: &Summary) -> &str {
    s.formation.reference.as_deref().unwrap_or("—")
}

/// The title and the table of what was run: config, seed, clock, robots and their offsets,
/// ticks, outcome, data coverage and the RMS window.
fn overview_section(md: &mut String, input: &ReportInput, s: &Summary) {
    let from = s.rms_from_s;
    let _ = writeln!(md, "# {}: {}\n", cell(&s.experiment), cell(&s.description));
    let _ = writeln!(md, "| | |\n|---|---|");
    let _ = writeln!(md, "| Config | `{}` |", cell(&s.config));
    let _ = writeln!(md, "| Seed | {} |", s.seed);
    let _ = writeln!(md, "| Clock | {} |", cell(&s.clock));
    let bus = match s.bus.as_str() {
        "none" => {
            "**open** (`[security] mode = \"none\"`): anyone who reached the router could read \
                   and write every key"
                .to_owned()
        }
        "" => "not recorded".to_owned(),
        mode => format!("authenticated (`{mode}`): each role put and read only its own keys"),
    };
    let _ = writeln!(md, "| Bus | {bus} |");
    let robots: Vec<String> = input
        .robots
        .iter()
        .zip(&s.per_robot)
        .enumerate()
        .map(|(i, (info, r))| {
            let role = if i == 0 { ", reference" } else { "" };
            format!("{} (p* = {}{role})", cell(&info.name), offset(r.offset_m))
        })
        .collect();
    let robots = if robots.is_empty() { "none".to_owned() } else { robots.join(", ") };
    let _ = writeln!(md, "| Robots | {robots} |");
    let _ = writeln!(md, "| Ticks | {} (last t = {} s) |", s.ticks, num(s.duration_s, 3));
    let _ = writeln!(md, "| Outcome | {} |", cell(&s.run.outcome.to_string()));
    let _ = writeln!(md, "| Data | {} |", coverage(s));
    let _ = writeln!(md, "| RMS window | t ≥ {from} s |\n");
    let _ = writeln!(
        md,
        "The exact command line is not recorded here; the run is reproduced from the config \
         and seed above.\n"
    );
}

/// The headline metrics per robot in the style of the paper's Tables I–III, and how they are
/// defined.
fn headline_section(md: &mut String, s: &Summary) {
    let from = s.rms_from_s;
    let reference = reference_name(s);
    let _ = writeln!(md, "## Headline metrics (cf. Tables I–III)\n");
    let _ = writeln!(
        md,
        "| Robot | Missed measurements | sup_{{k≥1}} ‖P_k‖₂ | Σ_{{k≥1}} ‖P_k‖₂ | \
         sup, from the first fix | Σ, from the first fix | \
         RMS formation error, estimate (m) | RMS formation error, truth (m) | \
         Iteration time, µs: mean (min–max) |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (i, r) in s.per_robot.iter().enumerate() {
        let (est, truth) = if i == 0 {
            ("reference".to_owned(), "reference".to_owned())
        } else {
            let pair = s.formation.pair_of(&r.name);
            (
                num(pair.and_then(|p| p.estimate.rms_m), 3),
                num(pair.and_then(|p| p.truth.and_then(|t| t.rms_m)), 3),
            )
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {est} | {truth} | {} |",
            cell(&r.name),
            missed(r),
            num(r.covariance.p_norm.sup, 3),
            num(r.covariance.p_norm.sum, 2),
            num(r.covariance.p_norm_from_fix.sup, 3),
            num(r.covariance.p_norm_from_fix.sum, 2),
            iteration(r),
        );
    }
    let _ = writeln!(
        md,
        "\nRMS formation error of robot i: RMS(p*_i1, p̂_i1) = sqrt(mean ‖(p̂_i − p̂_1) − \
         (p*_i − p*_1)‖²) in the x-y plane over t ≥ {from} s, against the reference robot \
         {} (the paper's RMS(p*_21, p̂_21) for i = 2); \"truth\" is the same on ground truth. \
         sup and Σ of ‖P_k‖₂ run over ticks k ≥ 1 (the paper's window), and over the ticks \
         from the robot's first associated position on (before it the filter has not locked \
         on). \"—\": no data.\n",
        cell(reference)
    );
}

/// The team's consensus error, and each robot's pair with the reference robot.
fn team_section(md: &mut String, s: &Summary) {
    let from = s.rms_from_s;
    let reference = reference_name(s);
    let _ = writeln!(md, "## Team\n");
    match &s.formation.consensus {
        Some(c) => {
            let _ = writeln!(
                md,
                "- Consensus error, RMS over robots and ticks (t ≥ {from} s) of \
                 (p_i − p*_i) − mean_j (p_j − p*_j) in x-y: estimate {} m, truth {} m \
                 ({} complete ticks, {} incomplete ticks skipped, {} without full truth).",
                num(c.estimate.rms_m, 3),
                num(c.truth.and_then(|t| t.rms_m), 3),
                c.complete_ticks,
                c.incomplete_ticks,
                c.truth_missing,
            );
        }
        None => {
            let _ = writeln!(md, "- Consensus error: fewer than two robots.");
        }
    }
    for r in s.per_robot.iter().skip(1) {
        let key = pair_key(&r.name, reference);
        if let Some(p) = s.formation.pairs.get(&key) {
            let _ = writeln!(
                md,
                "- Pair {}: p*_i − p*_1 = {}, {} paired ticks ({} in the RMS, {} before \
                 t = {from} s, {} invalid), {} unpaired ticks skipped, {} without truth.",
                cell(&key),
                offset(p.desired_offset_m),
                p.paired_ticks,
                p.estimate.samples,
                p.estimate.before_start,
                p.estimate.invalid,
                p.unpaired_ticks,
                p.truth_missing,
            );
        }
    }
}

/// The per-robot filter and timing diagnostics, and what the summary skipped of the logs.
fn diagnostics_section(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "\n## Per-robot diagnostics\n");
    let _ = writeln!(
        md,
        "| Robot | Ticks | Mean NIS (accepted) | Obs. ratio final (min) | P not pos. def. | \
         Stale neighbours | Iteration p50 / p99 (µs) | Position RMS vs truth 3-D / x-y (m) | \
         Non-finite values |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &s.per_robot {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} ({}) | {} | {} | {} | {} / {} | {} |",
            cell(&r.name),
            r.log.ticks_logged,
            num(r.measurements.nis_mean, 2),
            num(r.observability.obs_ratio_final, 3),
            num(r.observability.obs_ratio_min, 3),
            r.covariance.positive_definite_losses,
            r.neighbours_stale_total,
            r.timing
                .iteration_us
                .map_or_else(|| "—".into(), |t| format!("{:.1} / {:.1}", t.p50, t.p99)),
            num(r.position_error.rms_xyz_m, 3),
            num(r.position_error.rms_xy_m, 3),
            r.log.non_finite_values,
        );
    }
    let d = &s.data;
    let _ = writeln!(
        md,
        "\nData: {} rows; skipped: {} of unknown robots, {} repeated (robot, tick), {} \
         non-finite values.\n",
        d.rows, d.unknown_robot_rows, d.duplicate_rows, d.non_finite_values
    );
}

/// The figures, each as its PNG with a link to its SVG.
fn figures_section(md: &mut String) {
    let _ = writeln!(md, "## Figures\n");
    for (name, title) in FIGURE_TITLES {
        let _ = writeln!(md, "### {title}\n");
        let _ = writeln!(md, "![{title}](plots/{name}.png)\n");
        let _ = writeln!(md, "[SVG](plots/{name}.svg)\n");
    }
}
