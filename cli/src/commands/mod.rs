pub mod bench;
pub mod evaluate;
pub mod mpc;
pub mod paper;

use std::path::Path;

use anyhow::Context;

/// Reads and parses a JSON file, naming the file and the offending field on failure.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("invalid JSON in {}", path.display()))
}
