//! advswarm attacker: the adversarial-perception models of the paper (Sec. IV, experiment sets
//! I–III) as a library with no I/O.
//!
//! The attacker node receives robot r's raw [`Detections`](advswarm_protocol::Detections) each
//! tick, calls [`Tamper::apply`], and publishes [`Outcome::boxes`] after
//! [`Outcome::delay_s`] unless [`Outcome::lost`], together with [`Outcome::to_log`].
//!
//! Models (each an optional `[attack.*]` sub-table, see [`AttackConfig`]):
//! - misclassification β_k ~ Bin(n, p): n Bernoulli(p) trials over the K ticks of the run, trial
//!   j active for the ticks k with ⌊k·n/K⌋ = j; while active every target-class box is
//!   relabelled (or removed);
//! - spurious boxes b, q from the nominal target box, with an optional Bin(n_s, p_s) schedule;
//! - bias: an additive `dxywh` on the nominal target box;
//! - latency and loss: a fixed / uniform / exponential delay per message, loss with `drop_p`.
//!
//! Within a tick: bias → spurious → misclassification → latency (see [`Tamper`]).
//!
//! Image-level models (`[attack.image.*]`, see [`ImageConfig`] and [`image`]) act on the
//! pixels of the target's camera frames instead, through [`ImageTamper`]: noise under an L∞
//! budget, occlusion of the target's box, pasted copies of the target, and the replay of an
//! offline perturbation; the attacker node decodes and re-encodes the frames.
//!
//! Randomness: each model has its own ChaCha8 generator keyed by (seed, stream, model), so
//! enabling one model never shifts another's numbers; schedules are drawn up front and
//! per-tick draws are addressed by the tick (ChaCha stream = tick), so outcomes do not depend
//! on the messages nor on the order of earlier calls.

#![warn(missing_docs)]

pub mod compromise;
pub mod config;
mod error;
pub mod image;
pub mod schedule;
mod tamper;

pub use compromise::{Compromise, CompromisedConfig, Lie};
pub use config::{
    AttackConfig, BiasConfig, DelayModel, ImageConfig, LatencyConfig, MisclassificationConfig,
    NoiseConfig, NoiseKind, NoiseScale, OcclusionConfig, OcclusionFill, PasteConfig,
    PerturbationConfig, ScheduleConfig, SpuriousConfig, Window,
};
pub use error::AttackError;
pub use image::{ImageAttackError, ImageOutcome, ImageTamper};
pub use schedule::AttackSchedule;
pub use tamper::{Outcome, Tamper};

/// Re-exported so users need not name the protocol crate for the box type.
pub use advswarm_protocol::Detection;
