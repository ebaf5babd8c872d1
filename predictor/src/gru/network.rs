//! The GRU networks (the paper's stack and the encoder-decoder) assembled from named tensors, and their forward pass.

use std::collections::HashMap;

use nalgebra::{DMatrix, DVector};

use super::config::{Architecture, GruConfig};
use super::layers::{Gru, LayerNorm, Linear};
use crate::error::PredictorError;

/// The network's layers, built from named tensors.
#[derive(Debug, Clone)]
pub enum Network {
    Paper { gru1: Gru, norm1: LayerNorm, fc1: Linear, gru2: Gru, fc2: Linear },
    Seq2seq { encoder: Gru, decoder: Gru, head: Linear },
}

/// Named f32 tensors, shapes checked against [`GruConfig::tensor_shapes`].
pub struct TensorMap {
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
}

impl TensorMap {
    pub fn new(config: &GruConfig, tensors: HashMap<String, (Vec<usize>, Vec<f32>)>) -> Result<Self, PredictorError> {
        for (name, shape) in config.tensor_shapes() {
            match tensors.get(&name) {
                None => return Err(PredictorError::weights(format!("missing tensor `{name}`"))),
                Some((s, _)) if *s != shape => {
                    return Err(PredictorError::weights(format!(
                        "tensor `{name}` has shape {s:?}, the config needs {shape:?}"
                    )))
                }
                Some(_) => {}
            }
        }
        Ok(Self { tensors })
    }

    /// Row-major `[rows, cols]` tensor as a matrix.
    fn matrix(&self, name: &str) -> DMatrix<f32> {
        let (shape, data) = &self.tensors[name];
        DMatrix::from_row_slice(shape[0], shape[1], data)
    }

    fn vector(&self, name: &str) -> DVector<f32> {
        DVector::from_column_slice(&self.tensors[name].1)
    }

    fn gru(&self, name: &str) -> Gru {
        Gru {
            weight_ih: self.matrix(&format!("{name}.weight_ih_l0")),
            weight_hh: self.matrix(&format!("{name}.weight_hh_l0")),
            bias_ih: self.vector(&format!("{name}.bias_ih_l0")),
            bias_hh: self.vector(&format!("{name}.bias_hh_l0")),
        }
    }

    fn linear(&self, name: &str) -> Linear {
        Linear::new(self.matrix(&format!("{name}.weight")), self.vector(&format!("{name}.bias")))
    }
}

impl Network {
    pub fn from_tensors(config: &GruConfig, t: &TensorMap) -> Self {
        match config.architecture {
            Architecture::Paper => Network::Paper {
                gru1: t.gru("gru1"),
                norm1: LayerNorm { weight: t.vector("norm1.weight"), bias: t.vector("norm1.bias") },
                fc1: t.linear("fc1"),
                gru2: t.gru("gru2"),
                fc2: t.linear("fc2"),
            },
            Architecture::Seq2seq => {
                Network::Seq2seq { encoder: t.gru("encoder"), decoder: t.gru("decoder"), head: t.linear("head") }
            }
        }
    }
}

/// The batched matrix formulation of the forward pass: the oracle the kernels are tested against.
#[cfg(test)]
pub(crate) mod reference {
    use nalgebra::DMatrix;

    use super::Network;

    impl Network {
        /// Normalised history (one `2 x B` matrix per step) to normalised future (one `2 x B` per step).
        pub fn forward(&self, history: &[DMatrix<f32>], future_len: usize) -> Vec<DMatrix<f32>> {
            let batch = history[0].ncols();
            match self {
                Network::Paper { gru1, norm1, fc1, gru2, fc2 } => {
                    let mut hidden1 = gru1.forward_sequence(history, DMatrix::zeros(gru1.hidden(), batch));
                    let features: Vec<DMatrix<f32>> = hidden1
                        .iter_mut()
                        .map(|h| {
                            norm1.forward_in_place(h);
                            fc1.forward(h).map(|v| v.max(0.0))
                        })
                        .collect();
                    let hidden2 = gru2.forward_sequence(&features, DMatrix::zeros(gru2.hidden(), batch));
                    hidden2.iter().map(|h| fc2.forward(h)).collect()
                }
                Network::Seq2seq { encoder, decoder, head } => {
                    let mut h = DMatrix::zeros(encoder.hidden(), batch);
                    let mut gh = DMatrix::zeros(3 * encoder.hidden(), batch);
                    for x in history {
                        encoder.step(&encoder.project_input(x), &mut h, &mut gh);
                    }
                    // The decoder's input is the encoder's final state at every step: project it once.
                    let context = decoder.project_input(&h);
                    let mut out = Vec::with_capacity(future_len);
                    for _ in 0..future_len {
                        decoder.step(&context, &mut h, &mut gh);
                        out.push(head.forward(&h));
                    }
                    out
                }
            }
        }
    }
}
