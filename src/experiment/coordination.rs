//! `[coordination]`: the parameters of the consensus controller (eq. ctrl_pr) and of the
//! command path down to the Tello's rc percentages.

use advswarm_agent::coordination::{
    AltitudePidConfig, ConsensusGains, ReferenceVelocity, TelloRcConfig, TiltSaturation,
};
use serde::{Deserialize, Serialize};

/// `[coordination]`: eq. ctrl_pr and the command path.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoordinationSection {
    /// α, γ of eq. ctrl_pr.
    pub gains: ConsensusGains,
    /// v_ref profile.
    pub reference: ReferenceVelocity,
    /// Tilt limit.
    pub saturation: TiltSaturation,
    /// Tilt → Tello rc percent.
    pub rc: TelloRcConfig,
    /// Altitude loop.
    pub altitude: AltitudePidConfig,
}
