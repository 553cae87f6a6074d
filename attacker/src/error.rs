//! Errors of the attacker library.

/// A bad `[attack]` configuration. The message starts with the offending field's TOML path,
/// e.g. `attack.spurious.q: -1 is not a finite, non-negative number`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttackError {
    /// A field holds a value the models cannot use.
    #[error("{field}: {reason}")]
    Invalid {
        /// TOML path of the field (`attack.misclassification.p`, ...).
        field: String,
        /// What is wrong with it.
        reason: String,
    },
}

impl AttackError {
    /// TOML path of the offending field.
    pub fn field(&self) -> &str {
        match self {
            AttackError::Invalid { field, .. } => field,
        }
    }
}
