//! `<robot>/state`: the estimator's output, shared with neighbours.

use std::fmt;

use serde::de::{Error, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::{Vec3, impl_message};
use crate::{Header, RobotId, Topic};

/// A 6x6 covariance, row-major, over the state `[p; v]`. On the wire: an array of exactly 36
/// numbers; any other length is a decode error ([`DecodeError::InvalidField`](crate::DecodeError)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance6(pub [f64; 36]);

impl Covariance6 {
    /// The zero matrix.
    pub const ZERO: Covariance6 = Covariance6([0.0; 36]);

    /// A diagonal covariance.
    pub fn diagonal(d: [f64; 6]) -> Self {
        let mut m = [0.0; 36];
        for (i, v) in d.into_iter().enumerate() {
            m[i * 6 + i] = v;
        }
        Covariance6(m)
    }

    /// Entry at row `i`, column `j` (both < 6).
    ///
    /// # Panics
    /// If `i` or `j` is 6 or more.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        assert!(i < 6 && j < 6, "covariance index out of range");
        self.0[i * 6 + j]
    }
}

impl Default for Covariance6 {
    fn default() -> Self {
        Covariance6::ZERO
    }
}

impl Serialize for Covariance6 {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut t = serializer.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance6 {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct CovVisitor;
        impl<'de> Visitor<'de> for CovVisitor {
            type Value = Covariance6;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of 36 numbers (6x6 covariance, row-major)")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance6, A::Error> {
                let mut m = [0.0; 36];
                let mut n = 0usize;
                while let Some(v) = seq.next_element::<f64>()? {
                    if n < 36 {
                        m[n] = v;
                    }
                    n += 1;
                }
                if n != 36 {
                    return Err(A::Error::invalid_length(n, &self));
                }
                Ok(Covariance6(m))
            }
        }
        // A seq, not a tuple: a wrong length must be our InvalidField error, with its count.
        deserializer.deserialize_seq(CovVisitor)
    }
}

/// The estimate of one robot (key `advswarm/<swarm>/<robot>/state`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Common header.
    pub header: Header,
    /// Position of the robot minus the landmark, in W, m.
    pub position: Vec3,
    /// Velocity in W, m/s.
    pub velocity: Vec3,
    /// Covariance of `[position; velocity]`.
    pub covariance: Covariance6,
    /// Whether a position measurement was accepted this tick (β̄_k).
    pub position_measured: bool,
    /// Observability quality ratio Tr(W_AD)/Tr(W_SD) (eq:obs_quality).
    pub obs_ratio: f64,
    /// Whether the estimate has been fixed by at least one accepted measurement: `false` while
    /// it is still the prior x̂_0 (neighbours then leave it out of eq. ctrl_pr rather than take
    /// the landmark for the robot's position). Absent: unknown, used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub localized: Option<bool>,
    /// The neighbours this robot's sight check accuses now (alarms raised on `<robot>/alarm`),
    /// so that the team can leave out a robot enough others accuse (`[defence] quorum`). Absent:
    /// none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub accuses: Vec<RobotId>,
}

impl_message!(State, Topic::State);
