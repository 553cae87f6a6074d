//! The report's "Monitors" section: per robot, every monitor that ran, how often it alarmed and
//! when (`agent-<robot>.stats.json` → `monitors`, written by `node::agent::watch`).

use advswarm_experiment::summary::Summary;
use std::fmt::Write;

/// Alarm intervals listed per monitor before "…".
const SHOWN: usize = 4;

/// `[a–b)` tick intervals, the first few.
fn intervals(list: &[[u64; 2]]) -> String {
    if list.is_empty() {
        return "—".to_owned();
    }
    let mut out: Vec<String> = list.iter().take(SHOWN).map(|[a, b]| format!("{a}–{b}")).collect();
    if list.len() > SHOWN {
        out.push(format!("… ({} in all)", list.len()));
    }
    out.join(", ")
}

/// Renders the section (nothing when no agent ran monitors).
pub(super) fn section(md: &mut String, s: &Summary) {
    let agents = &s.run.stats.agents;
    if agents.values().all(|a| a.monitors.is_none()) {
        return;
    }
    let _ = writeln!(md, "\n## Monitors\n");
    let _ = writeln!(
        md,
        "Each monitor's threshold comes from its false-alarm rate (`[monitor]`); an alarm is an \
         interval of ticks whose statistic exceeded it. Onsets per 1000 monitored ticks on an \
         unattacked run are false alarms. The figures shade each robot's alarms in its colour.\n"
    );
    let _ = writeln!(
        md,
        "| Robot | Monitor | Evaluated | Alarms | Per 1000 ticks | Ticks in alarm | Threshold | \
         Intervals (ticks) |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---|");
    for (name, a) in agents {
        let Some(m) = &a.monitors else { continue };
        for r in &m.monitors {
            let monitor = match &r.about {
                Some(about) => format!("{} ({about})", r.monitor),
                None => r.monitor.clone(),
            };
            let per_1000 = if m.ticks > 0 {
                format!("{:.2}", 1000.0 * r.intervals.len() as f64 / m.ticks as f64)
            } else {
                "—".to_owned()
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {per_1000} | {} | {} | {} |",
                super::markdown::cell(name),
                super::markdown::cell(&monitor),
                r.evaluated,
                r.intervals.len(),
                r.alarm_ticks,
                r.threshold.map_or_else(|| "—".to_owned(), |t| format!("{t:.3}")),
                intervals(&r.intervals),
            );
        }
        if m.isolated > 0 {
            let _ = writeln!(
                md,
                "\n{}: {} neighbour-ticks left out of eq. ctrl_pr by `[defence]`.",
                super::markdown::cell(name),
                m.isolated
            );
        }
    }
    md.push('\n');
}
