//! advswarm agent core: the paper's perception geometry, estimation and coordination (Sections II–III),
//! as a library with no network I/O. The node runtime that wires it to Zenoh lives elsewhere.
//!
//! Layers, one role each (Stone Soup style):
//! - [`camera`]: pinhole model and frames; [`localization`]: box → relative position and R_pos
//!   (eq. unc_localization), [`rejection`]: why a box was not used;
//! - [`filter`]: predictor and updaters of the Kalman filter with intermittent measurements
//!   (eq. kalman_filter); [`gating`]: Mahalanobis gate and nearest-neighbour association
//!   (eq. mahalanobis_dist); [`observability`]: eq. obs_quality online;
//! - [`estimator`]: the per-frame pipeline over all of the above;
//! - [`coordination`]: consensus law (eq. ctrl_pr), reference velocity, tilt and Tello rc mapping, altitude loop;
//! - [`perception`]: the learned detector (paper Fig. 2): letterbox, YOLO decoders, NMS and class
//!   map, and the ONNX model run by ONNX Runtime through `ort` (loaded at run time);
//! - [`metrics`]: run metrics of the paper's Tables I–III; [`linalg`]: shared small matrix helpers.

pub mod camera;
pub mod coordination;
pub mod estimator;
pub mod filter;
pub mod gating;
pub mod linalg;
pub mod localization;
pub mod metrics;
pub mod observability;
pub mod perception;
pub mod rejection;
pub mod tello;
