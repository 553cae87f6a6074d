//! Reading TOML configuration files with errors that name the file and the field.

use anyhow::Context;
use serde::de::DeserializeOwned;
use std::path::Path;

/// Reads and parses a TOML file into `T` (whose serde derives reject unknown fields).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    parse_toml(&text).with_context(|| format!("invalid config {}", path.display()))
}

/// Parses TOML into `T`; a bad value's error starts with its dotted path (`network.mode: …`),
/// which TOML's own message (a line and column) leaves out.
pub fn parse_toml<T: DeserializeOwned>(text: &str) -> anyhow::Result<T> {
    let doc = toml::Deserializer::parse(text)?;
    serde_path_to_error::deserialize(doc).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // A document-level error (a missing section) has no path worth naming.
        if path == "." { anyhow::anyhow!(inner) } else { anyhow::anyhow!("{path}: {inner}") }
    })
}
