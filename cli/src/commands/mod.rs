//! The subcommands of `lanechange`, one module each, and the JSON reading they share.

pub mod bench;
pub mod dataset;
pub mod evaluate;
pub mod mpc;
pub mod paper;
pub mod predict;
pub mod train_predictor;

use std::path::Path;

use anyhow::Context;

/// Reads and parses a JSON file, naming the file and the path of the offending field on failure.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let at = e.path().to_string();
        let where_ = if at == "." { String::new() } else { format!(" at `{at}`") };
        anyhow::anyhow!("invalid JSON in {}{where_}: {}", path.display(), e.inner())
    })
}
