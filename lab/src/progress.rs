//! Progress you can see: on a terminal a bar with the count, the time so far
//! and an ETA (indicatif); anywhere else — CI logs, pipes, the tests' captured stderr — the plain lines
//! the launcher always printed, so nothing a script reads changes.
//!
//! [`Progress::line`] is how anything that reports while a bar is drawn prints: above the bar,
//! which is then drawn again, instead of a line torn through it.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

/// One count of `total` steps shown as it advances.
#[derive(Debug)]
pub struct Progress {
    /// `None` when stderr is no terminal: plain lines only.
    bar: Option<ProgressBar>,
    total: u64,
    /// The next step at which a plain line is due (every tenth of `total`).
    next_line: u64,
}

impl Progress {
    /// A count of `total` `unit`s ("ticks", "runs"): a bar when stderr is a terminal.
    pub fn new(total: u64, unit: &str) -> Self {
        Self::with_bar(std::io::stderr().is_terminal(), total, unit)
    }

    /// As [`Self::new`], the terminal decided by the caller (tests).
    fn with_bar(terminal: bool, total: u64, unit: &str) -> Self {
        let bar = terminal.then(|| {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let template = format!(
                "{{bar:40}} {{pos}}/{{len}} {unit}  {{elapsed}} elapsed, ETA {{eta}}  {{msg}}"
            );
            // The template is ours and valid; the fallback keeps a bar if indicatif disagrees.
            let style = ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar
        });
        Self { bar, total, next_line: Self::tenth(total) }
    }

    fn tenth(total: u64) -> u64 {
        (total / 10).max(1)
    }

    /// Whether a bar is drawn (else plain lines).
    #[cfg(test)]
    pub fn is_bar(&self) -> bool {
        self.bar.is_some()
    }

    /// Moves the count to `done` with a short message (`t = 3.50 s`). Without a bar, returns
    /// the plain line due at this step (every tenth of the total), for the caller to print with
    /// its own words; with a bar, `None`.
    pub fn set(&mut self, done: u64, message: impl FnOnce() -> String) -> Option<String> {
        match &self.bar {
            Some(bar) => {
                bar.set_position(done);
                bar.set_message(message());
                None
            }
            None if done >= self.next_line => {
                let step = Self::tenth(self.total);
                self.next_line = done / step * step + step;
                Some(message())
            }
            None => None,
        }
    }

    /// One step more.
    pub fn inc(&self) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
        }
    }

    /// Prints a line: above the bar, or on stderr.
    pub fn line(&self, text: &str) {
        match &self.bar {
            Some(bar) => bar.println(text),
            None => eprintln!("{text}"),
        }
    }

    /// Clears the bar (the lines printed above it stay).
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_terminal_a_line_is_due_every_tenth() {
        let mut p = Progress::with_bar(false, 1000, "ticks");
        assert!(!p.is_bar());
        let due: Vec<u64> = (0..1000)
            .filter_map(|k| p.set(k + 1, || format!("{}", k + 1)))
            .map(|s| s.parse().unwrap())
            .collect();
        assert_eq!(due, (1..=10).map(|i| i * 100).collect::<Vec<_>>());
        // Fewer steps than ten: every step.
        let mut short = Progress::with_bar(false, 3, "runs");
        assert_eq!((1..=3).filter_map(|k| short.set(k, String::new)).count(), 3);
        // A count that jumps (a late clock sample) gives one line, then the next tenth.
        let mut jumpy = Progress::with_bar(false, 1000, "ticks");
        assert!(jumpy.set(350, String::new).is_some());
        assert!(jumpy.set(360, String::new).is_none());
        assert!(jumpy.set(400, String::new).is_some());
    }

    #[test]
    fn with_a_bar_no_plain_line_is_due() {
        let mut p = Progress::with_bar(true, 10, "runs");
        assert!(p.is_bar());
        assert!((1..=10).all(|k| p.set(k, String::new).is_none()));
        p.inc();
        p.finish();
    }
}
