//! advswarm agent core: the paper's perception geometry, estimation and coordination (Sections
//! II–III) and one robot's per-tick pipeline, as a library without network I/O; ONNX Runtime is
//! behind the cargo feature `onnx` (on by default; the simulator does without it). The Tello SDK
//! is the `advswarm-tello` crate; the process that wires the pipeline to Zenoh is
//! `advswarm-nodes`' agent.
//!
//! Layers, one role each (Stone Soup style):
//! - [`camera`]: pinhole model and frames; [`localization`]: box → relative position and R_pos
//!   (eq. unc_localization), [`rejection`]: why a box was not used;
//! - [`filter`]: predictor and updaters of the Kalman filter with intermittent measurements
//!   (eq. kalman_filter); [`gating`]: Mahalanobis gate and nearest-neighbour association
//!   (eq. mahalanobis_dist); [`observability`]: eq. obs_quality online;
//! - [`estimator`]: the per-frame estimation over all of the above; [`initiation`]: when a
//!   track counts as started (hold until the first fix, or fly on the prior);
//! - [`pipeline`]: one robot's whole tick (estimator → initiator → consensus → tilt → altitude →
//!   rc), configured by [`pipeline::PipelineConfig`], reporting a [`pipeline::TickReport`];
//! - [`coordination`]: consensus law (eq. ctrl_pr), reference velocity, tilt and Tello rc mapping, altitude loop;
//! - [`perception`]: the learned detector (paper Fig. 2): letterbox, YOLO decoders, NMS and class
//!   map, and (feature `onnx`) the ONNX model run by ONNX Runtime through `ort`, loaded at run time;
//! - [`monitor`]: attack monitors (NIS χ², CUSUMs on misses and gated boxes, observability drop,
//!   neighbours checked by sight), each with its threshold from a stated false-alarm rate;
//! - [`metrics`]: run metrics of the paper's Tables I–III; [`linalg`]: shared small matrix helpers;
//! - [`range`]: the range checks every config is validated with; [`trace`]: a recorded trace's
//!   line (`advswarm replay`'s input) and its rotation check.

#![warn(missing_docs)]

pub mod camera;
pub mod coordination;
pub mod estimator;
pub mod filter;
pub mod gating;
pub mod initiation;
pub mod linalg;
pub mod localization;
pub mod metrics;
pub mod monitor;
pub mod observability;
pub mod perception;
pub mod pipeline;
pub mod range;
pub mod rejection;
pub mod trace;
