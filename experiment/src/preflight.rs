//! The pre-flight checks of a drone as a report for the terminal (`advswarm fly`, the agent).

use advswarm_protocol::PreflightCheck;

/// One line per check, for the terminal: `  battery  ok      87 % …` or `FAILED` with the
/// remedy on the next line.
pub fn describe(robot: &str, drone: &str, checks: &[PreflightCheck]) -> String {
    use std::fmt::Write;
    let verdict =
        if !checks.is_empty() && checks.iter().all(|c| c.passed) { "ready" } else { "NOT READY" };
    let mut s = format!("{robot} ({drone}): {verdict}\n");
    for c in checks {
        let mark = if c.passed { "ok" } else { "FAILED" };
        let _ = writeln!(s, "  {:<9}{mark:<8}{}", c.name, c.detail);
        if !c.passed && !c.remedy.is_empty() {
            let _ = writeln!(s, "  {:<17}→ {}", "", c.remedy);
        }
    }
    s
}
