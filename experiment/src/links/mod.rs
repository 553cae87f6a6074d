//! `[network.links]`: the medium between robots — what becomes of the messages one agent reads
//! from another (states, with their claims and accusations). Defaults for every link, overrides
//! per directed link or per group in file order, all on a schedule like σ(t); resolved into a
//! [`LinkPlan`] at load, so that a bad value is refused, naming its field, before any process
//! starts. The model itself (loss laws, delay and jitter, rate limit, range) is
//! [`advswarm_sim::medium`].
//!
//! ```toml
//! [network.links]
//! loss = 0.2                                   # or { good_to_bad = 0.05, bad_to_good = 0.3 }
//! delay_s = 0.02
//! jitter = { law = "uniform", scale_s = 0.01 }
//! range = { disc_m = 3.0 }                     # or { d50_m = 3.0, width_m = 0.4 }
//! groups = { left = ["r1", "r2"], right = ["r3", "r4"] }
//!
//! [[network.links.link]]
//! between = "left<->right"                     # also "r1->r2", "*->r3"
//! loss = 1.0
//!
//! [[network.links.schedule]]                   # the whole model from 20 s on
//! from_s = 20.0
//! loss = 0.05
//! ```

mod plan;
#[cfg(test)]
mod tests;

pub use plan::{LinkEnd, LinkPlan, LinkRule};

use advswarm_sim::medium::{Jitter, LinkParams, Loss, Range};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// `[network.links]`: the model from tick 0 and its schedule.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinksSection {
    /// Seed of the medium's draws; absent = the run's seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Named sets of robots, for `between`: a group name stands for each of its robots.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub groups: BTreeMap<String, Vec<String>>,
    /// Every link's loss law: a probability, or a Gilbert–Elliott table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<Loss>,
    /// Every link's fixed delay, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_s: Option<f64>,
    /// Every link's delay jitter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
    /// Every link's rate limit, messages a second.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Every link's range law, on the simulated true positions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<Range>,
    /// Overrides, applied in order after the defaults; a later one wins for the fields it sets.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub link: Vec<LinkOverride>,
    /// From `from_tick` (or `from_s`) on, the entry's model replaces the one before (sorted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schedule: Vec<LinksSwitch>,
}

/// One entry of the links' schedule: the whole model (defaults and overrides) from its tick on;
/// what it leaves out is a perfect link.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinksSwitch {
    /// First tick of this model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_tick: Option<u64>,
    /// First time of this model, s (rounded to the nearest tick; exclusive with `from_tick`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_s: Option<f64>,
    /// Every link's loss law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<Loss>,
    /// Every link's fixed delay, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_s: Option<f64>,
    /// Every link's delay jitter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
    /// Every link's rate limit, messages a second.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Every link's range law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<Range>,
    /// Overrides, as in `[[network.links.link]]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub link: Vec<LinkOverride>,
}

/// `[[network.links.link]]`: the links `between` names get the fields this entry sets.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkOverride {
    /// `A->B` (the messages of A's robots to B's) or `A<->B` (both ways), where A and B are a
    /// robot, a group or `*` (every robot).
    pub between: String,
    /// Loss law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<Loss>,
    /// Fixed delay, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay_s: Option<f64>,
    /// Delay jitter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jitter: Option<Jitter>,
    /// Rate limit, messages a second.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Range law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<Range>,
}

/// The five link fields, as one table sets them (None = left as it was).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkSettings {
    /// Loss law.
    pub loss: Option<Loss>,
    /// Fixed delay, s.
    pub delay_s: Option<f64>,
    /// Delay jitter.
    pub jitter: Option<Jitter>,
    /// Rate limit, messages a second.
    pub rate_hz: Option<f64>,
    /// Range law.
    pub range: Option<Range>,
}

impl LinkSettings {
    /// `params` with the fields this table sets replaced.
    pub fn apply(&self, params: &mut LinkParams) {
        if let Some(l) = self.loss {
            params.loss = Some(l);
        }
        if let Some(d) = self.delay_s {
            params.delay_s = d;
        }
        if let Some(j) = self.jitter {
            params.jitter = Some(j);
        }
        if let Some(r) = self.rate_hz {
            params.rate_hz = Some(r);
        }
        if let Some(r) = self.range {
            params.range = Some(r);
        }
    }

    /// The settings as parameters of a link that had none.
    pub fn params(&self) -> LinkParams {
        let mut p = LinkParams::default();
        self.apply(&mut p);
        p
    }
}

impl LinksSection {
    /// The defaults from tick 0.
    pub fn settings(&self) -> LinkSettings {
        LinkSettings {
            loss: self.loss,
            delay_s: self.delay_s,
            jitter: self.jitter,
            rate_hz: self.rate_hz,
            range: self.range,
        }
    }
}

impl LinksSwitch {
    /// The entry's defaults.
    pub fn settings(&self) -> LinkSettings {
        LinkSettings {
            loss: self.loss,
            delay_s: self.delay_s,
            jitter: self.jitter,
            rate_hz: self.rate_hz,
            range: self.range,
        }
    }
}

impl LinkOverride {
    /// The fields this override sets.
    pub fn settings(&self) -> LinkSettings {
        LinkSettings {
            loss: self.loss,
            delay_s: self.delay_s,
            jitter: self.jitter,
            rate_hz: self.rate_hz,
            range: self.range,
        }
    }
}
