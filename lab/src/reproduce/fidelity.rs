//! The fidelity score of `advswarm reproduce`: for each metric of each row of the
//! paper's tables, whether the paper's value is what our runs give — inside our mean ± 2σ over
//! the seeds, or within ±25 % of our mean — and how many of the 48 (16 rows × RMS, sup, Σ) do.
//!
//! The rule is fixed before looking at any number: 2σ is the usual band of a mean ± spread, and
//! 25 % the relative tolerance the issue states, for rows whose seeds barely differ (σ ≈ 0) while
//! a real flight, one run on other hardware, cannot be closer than its own noise.

use super::Stat;
use serde::Serialize;

/// The relative tolerance: the paper's value within ±25 % of our mean.
pub(crate) const RELATIVE_TOLERANCE: f64 = 0.25;
/// The spread tolerance: the paper's value inside our mean ± 2σ.
pub(crate) const SIGMAS: f64 = 2.0;

/// Whether the paper's value `paper` reproduces from our runs `ours`; `None` without runs or
/// with a non-finite paper value (nothing to judge).
pub(crate) fn reproduced(paper: f64, ours: Option<Stat>) -> Option<bool> {
    let s = ours?;
    if !paper.is_finite() || !s.mean.is_finite() {
        return None;
    }
    let off = (paper - s.mean).abs();
    let within_spread = s.std.is_finite() && off <= SIGMAS * s.std;
    let within_relative = off <= RELATIVE_TOLERANCE * s.mean.abs();
    Some(within_spread || within_relative)
}

/// The mark of a verdict in tables.md: ✓ reproduced, ✗ not, – nothing to judge.
pub(crate) fn mark(verdict: Option<bool>) -> &'static str {
    match verdict {
        Some(true) => "✓",
        Some(false) => "✗",
        None => "–",
    }
}

/// A verdict as tables.csv writes it: `true`, `false` or empty.
pub(crate) fn csv_cell(verdict: Option<bool>) -> String {
    verdict.map_or(String::new(), |v| v.to_string())
}

/// The tally of one metric over the rows: how many reproduce out of how many could be judged
/// (rows without runs are not judged) and out of how many rows there are.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(crate) struct Tally {
    pub(crate) reproduced: usize,
    pub(crate) judged: usize,
    pub(crate) rows: usize,
}

impl Tally {
    pub(crate) fn add(&mut self, verdict: Option<bool>) {
        self.rows += 1;
        if let Some(v) = verdict {
            self.judged += 1;
            self.reproduced += usize::from(v);
        }
    }
}

/// The score of one `reproduce` run: per metric, in the paper's window and (for sup and Σ of
/// ‖P‖₂) from the first fix on. Written to fidelity.json beside the tables.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub(crate) struct Score {
    pub(crate) rms_p21: Tally,
    pub(crate) sup_p: Tally,
    pub(crate) sum_p: Tally,
    pub(crate) sup_p_from_fix: Tally,
    pub(crate) sum_p_from_fix: Tally,
}

impl Score {
    /// The paper's three metrics in its own window: the headline "N of 48".
    pub(crate) fn headline(&self) -> Tally {
        let all = [self.rms_p21, self.sup_p, self.sum_p];
        all.iter().fold(Tally::default(), |acc, t| Tally {
            reproduced: acc.reproduced + t.reproduced,
            judged: acc.judged + t.judged,
            rows: acc.rows + t.rows,
        })
    }

    /// The summary line of tables.md and of the command's output.
    pub(crate) fn summary_line(&self) -> String {
        let h = self.headline();
        let part = |t: Tally| format!("{}/{}", t.reproduced, t.judged);
        let mut line = format!(
            "Fidelity: {} of {} reproduce (RMS p21 {}, sup ‖P‖₂ {}, Σ ‖P‖₂ {}); from the first \
             fix: sup {}, Σ {}",
            h.reproduced,
            h.judged,
            part(self.rms_p21),
            part(self.sup_p),
            part(self.sum_p),
            part(self.sup_p_from_fix),
            part(self.sum_p_from_fix),
        );
        if h.judged < h.rows {
            line += &format!(" ({} of {} metrics had no runs)", h.rows - h.judged, h.rows);
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(mean: f64, std: f64) -> Option<Stat> {
        Some(Stat { mean, std, n: 10 })
    }

    #[test]
    fn inside_two_sigma_or_a_quarter_of_the_mean() {
        // Exp. 1's Σ‖P‖₂: the paper's 41.46 against 58 ± 1: 16.5 off, 2σ = 2, 25 % = 14.5.
        assert_eq!(reproduced(41.46, s(58.0, 1.0)), Some(false));
        // Against 52 ± 1: 10.5 off, inside 25 % (13).
        assert_eq!(reproduced(41.46, s(52.0, 1.0)), Some(true));
        // A wide spread admits it: 0.62 against 0.3 ± 0.2 (0.32 off, 2σ = 0.4; 25 % = 0.075).
        assert_eq!(reproduced(0.62, s(0.3, 0.2)), Some(true));
        assert_eq!(reproduced(0.62, s(0.3, 0.15)), Some(false));
        // Exactly on either boundary counts.
        assert_eq!(reproduced(1.25, s(1.0, 0.0)), Some(true));
        assert_eq!(reproduced(1.2, s(1.0, 0.1)), Some(true));
        assert_eq!(reproduced(1.2500001, s(1.0, 0.0)), Some(false));
        // Below the mean as above it.
        assert_eq!(reproduced(0.75, s(1.0, 0.0)), Some(true));
        assert_eq!(reproduced(0.7, s(1.0, 0.0)), Some(false));
    }

    #[test]
    fn nothing_to_judge_without_runs_or_numbers() {
        assert_eq!(reproduced(1.0, None), None);
        assert_eq!(reproduced(f64::NAN, s(1.0, 0.1)), None);
        assert_eq!(reproduced(1.0, s(f64::NAN, 0.1)), None);
        // A NaN spread falls back on the relative rule alone.
        assert_eq!(reproduced(1.1, s(1.0, f64::NAN)), Some(true));
    }

    #[test]
    fn the_tally_counts_judged_and_unjudged_rows() {
        let mut score = Score::default();
        for v in [Some(true), Some(false), None] {
            score.rms_p21.add(v);
            score.sup_p.add(Some(true));
            score.sum_p.add(v);
        }
        let h = score.headline();
        assert_eq!((h.reproduced, h.judged, h.rows), (5, 7, 9));
        let line = score.summary_line();
        assert!(
            line.starts_with("Fidelity: 5 of 7 reproduce (RMS p21 1/2, sup ‖P‖₂ 3/3"),
            "{line}"
        );
        assert!(line.ends_with("(2 of 9 metrics had no runs)"), "{line}");
        assert_eq!([mark(Some(true)), mark(Some(false)), mark(None)], ["✓", "✗", "–"]);
    }
}
