//! Reading TOML configuration files with errors that name the file.

use anyhow::Context;
use serde::de::DeserializeOwned;
use std::path::Path;

/// Reads and parses a TOML file into `T` (whose serde derives reject unknown fields).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))
}
