//! `[monitor]` and `[defence]`: the agents' attack monitors (the agent crate's
//! `MonitorConfig`, read as it is: every monitor on at its default false-alarm rate when the
//! section is absent) and what an agent does about their alarms.

pub use advswarm_agent::monitor::MonitorConfig as MonitorSection;

use crate::config::duration;
use serde::{Deserialize, Serialize};

/// `[defence]`: what an agent does when a monitor accuses a neighbour. Absent: nothing — alarms
/// are said on `<robot>/alarm`, logged and reported, and eq. ctrl_pr uses every neighbour.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DefenceSection {
    /// A neighbour this robot's sight check accuses, or `quorum` others do, leaves eq.
    /// ctrl_pr (a_ij = 0) from then until `hold_s` after the accusation ends (default true).
    pub isolate: bool,
    /// How long an accused neighbour stays out after its alarm clears, s, in (0, 86400]
    /// (default 2: the sight CUSUM clears within a few checks of the lie stopping, and a liar
    /// that pauses should not be trusted at once).
    pub hold_s: f64,
    /// A robot that at least this many others accuse (the `accuses` of their states) leaves
    /// eq. ctrl_pr too, in [1, 1000] (default 2 = f + 1 for one liar: then at least one accuser
    /// is honest, and a liar alone cannot isolate an honest robot).
    pub quorum: usize,
}

impl Default for DefenceSection {
    fn default() -> Self {
        Self { isolate: true, hold_s: 2.0, quorum: 2 }
    }
}

impl DefenceSection {
    /// Checks `hold_s` and `quorum`.
    ///
    /// # Errors
    /// `defence.hold_s …` when it is no duration, `defence.quorum …` out of its range.
    pub fn validate(&self) -> anyhow::Result<()> {
        duration("defence.hold_s", self.hold_s)?;
        advswarm_agent::range::count("defence.quorum", self.quorum, 1, 1000)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::DefenceSection;

    #[test]
    fn a_bad_hold_or_quorum_is_refused_by_name() {
        assert!(DefenceSection::default().validate().is_ok());
        for (d, field) in [
            (DefenceSection { hold_s: 0.0, ..DefenceSection::default() }, "defence.hold_s"),
            (DefenceSection { hold_s: f64::NAN, ..DefenceSection::default() }, "defence.hold_s"),
            (DefenceSection { quorum: 0, ..DefenceSection::default() }, "defence.quorum"),
        ] {
            let e = format!("{:#}", d.validate().unwrap_err());
            assert!(e.contains(field), "{e}");
        }
    }
}
