//! Weight files: safetensors with PyTorch's tensor names (so a model trained in PyTorch loads too) and the
//! [`GruConfig`] as JSON under the metadata key [`CONFIG_KEY`].

use std::collections::HashMap;
use std::path::Path;

use safetensors::{tensor::TensorView, Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use super::config::GruConfig;
use crate::error::PredictorError;

/// Metadata key holding the model config (JSON).
pub const CONFIG_KEY: &str = "lanechange_mpc.gru_config";

/// Metadata key holding the [`TrainingDataRecord`] (JSON), when the file was written by our trainer.
pub const TRAINING_DATA_KEY: &str = "lanechange_mpc.training_data";

/// Which data a model was trained on: enough to regenerate them and check that the bytes are the same.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingDataRecord {
    /// The data set's name (`lanechange train-predictor --data`).
    pub data: String,
    /// Seed of its generation and split.
    pub seed: u64,
    pub train_samples: usize,
    /// [`crate::dataset::Dataset::digest`] of the training split.
    pub train_digest: String,
}

/// A model in memory: config, named f32 tensors (row-major, PyTorch shapes) and its training data's record.
#[derive(Debug, Clone, PartialEq)]
pub struct GruWeights {
    pub config: GruConfig,
    pub tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    pub training_data: Option<TrainingDataRecord>,
}

impl GruWeights {
    /// Parses a safetensors file's bytes, rejecting corrupt files, non-f32 tensors and tensors that do not
    /// match the config.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PredictorError> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| PredictorError::weights(format!("corrupt or truncated safetensors file: {e}")))?;
        let config_json = header.metadata().as_ref().and_then(|m| m.get(CONFIG_KEY)).ok_or_else(|| {
            PredictorError::weights(format!("metadata key `{CONFIG_KEY}` (the model config) is missing"))
        })?;
        let config: GruConfig = serde_json::from_str(config_json)
            .map_err(|e| PredictorError::weights(format!("invalid model config in metadata: {e}")))?;
        config.validate()?;
        let training_data = match header.metadata().as_ref().and_then(|m| m.get(TRAINING_DATA_KEY)) {
            Some(json) => Some(
                serde_json::from_str(json)
                    .map_err(|e| PredictorError::weights(format!("invalid `{TRAINING_DATA_KEY}` in metadata: {e}")))?,
            ),
            None => None,
        };
        let file = SafeTensors::deserialize(bytes)
            .map_err(|e| PredictorError::weights(format!("corrupt safetensors file: {e}")))?;
        let mut tensors = HashMap::new();
        for (name, view) in file.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(PredictorError::weights(format!("tensor `{name}` is {:?}, expected F32", view.dtype())));
            }
            let data: Vec<f32> =
                view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            if data.iter().any(|v| !v.is_finite()) {
                return Err(PredictorError::weights(format!("tensor `{name}` holds non-finite values")));
            }
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        let weights = Self { config, tensors, training_data };
        super::network::TensorMap::new(&weights.config, weights.tensors.clone())?;
        Ok(weights)
    }

    pub fn load(path: &Path) -> Result<Self, PredictorError> {
        let bytes =
            std::fs::read(path).map_err(|e| PredictorError::weights(format!("cannot read {}: {e}", path.display())))?;
        Self::from_bytes(&bytes)
    }

    pub fn to_bytes(&self) -> Result<Vec<u8>, PredictorError> {
        let raw: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .tensors
            .iter()
            .map(|(name, (shape, data))| {
                (name.clone(), shape.clone(), data.iter().flat_map(|v| v.to_le_bytes()).collect())
            })
            .collect();
        let views = raw
            .iter()
            .map(|(name, shape, bytes)| TensorView::new(Dtype::F32, shape.clone(), bytes).map(|v| (name.clone(), v)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| PredictorError::weights(e.to_string()))?;
        let config = serde_json::to_string(&self.config).map_err(|e| PredictorError::weights(e.to_string()))?;
        let mut metadata = HashMap::from([(CONFIG_KEY.to_string(), config)]);
        if let Some(record) = &self.training_data {
            metadata.insert(
                TRAINING_DATA_KEY.to_string(),
                serde_json::to_string(record).map_err(|e| PredictorError::weights(e.to_string()))?,
            );
        }
        let bytes =
            safetensors::serialize(views, Some(metadata)).map_err(|e| PredictorError::weights(e.to_string()))?;
        canonical_header(bytes)
    }

    pub fn save(&self, path: &Path) -> Result<(), PredictorError> {
        std::fs::write(path, self.to_bytes()?)
            .map_err(|e| PredictorError::weights(format!("cannot write {}: {e}", path.display())))
    }
}

/// The file with its JSON header's keys sorted: safetensors writes the metadata map in hash order, which
/// differs between processes, and a trained model must be the same bytes every time (seeded training is
/// reproducible bit for bit). The header stays padded with spaces to a multiple of 8 bytes, as
/// safetensors writes it.
fn canonical_header(bytes: Vec<u8>) -> Result<Vec<u8>, PredictorError> {
    let corrupt = |e: String| PredictorError::weights(format!("serialised safetensors file: {e}"));
    let len_bytes: [u8; 8] =
        bytes.get(..8).and_then(|b| b.try_into().ok()).ok_or_else(|| corrupt("no header".into()))?;
    let header_len = u64::from_le_bytes(len_bytes) as usize;
    let header = bytes.get(8..8 + header_len).ok_or_else(|| corrupt("short header".into()))?;
    // serde_json's maps are ordered by key (no `preserve_order`), so this round trip sorts them.
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|e| corrupt(e.to_string()))?;
    let mut json = serde_json::to_vec(&value).map_err(|e| corrupt(e.to_string()))?;
    while json.len() % 8 != 0 {
        json.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + bytes.len() - 8 - header_len);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&bytes[8 + header_len..]);
    Ok(out)
}
