//! `[coordination]`: the parameters of the consensus controller (eq. ctrl_pr) and of the
//! command path down to the Tello's rc percentages. The section is the agent crate's
//! `CoordinationConfig`, which the pipeline is built from: one type, read as it is.

pub use advswarm_agent::pipeline::CoordinationConfig as CoordinationSection;
