//! PyTorch-compatible layers in nalgebra (f32). Batches are matrix columns: an input of `I` features for
//! `B` samples is an `I x B` matrix, so one GEMM serves the whole batch.

use nalgebra::{DMatrix, DVector};

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `nn.Linear`: `y = W x + b`, `W` is `[out, in]`.
#[derive(Debug, Clone)]
pub struct Linear {
    pub weight: DMatrix<f32>,
    pub bias: DVector<f32>,
}

impl Linear {
    pub fn forward(&self, x: &DMatrix<f32>) -> DMatrix<f32> {
        let mut y = &self.weight * x;
        for mut col in y.column_iter_mut() {
            col += &self.bias;
        }
        y
    }
}

/// `nn.LayerNorm` over the feature dimension (eps 1e-5, PyTorch's default).
#[derive(Debug, Clone)]
pub struct LayerNorm {
    pub weight: DVector<f32>,
    pub bias: DVector<f32>,
}

impl LayerNorm {
    const EPS: f32 = 1e-5;

    pub fn forward_in_place(&self, x: &mut DMatrix<f32>) {
        let n = x.nrows() as f32;
        for mut col in x.column_iter_mut() {
            let mean = col.sum() / n;
            let var = col.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
            let inv = 1.0 / (var + Self::EPS).sqrt();
            for (i, v) in col.iter_mut().enumerate() {
                *v = (*v - mean) * inv * self.weight[i] + self.bias[i];
            }
        }
    }
}

/// One-layer `nn.GRU` with PyTorch's gate order (r, z, n):
/// `r = s(W_ir x + b_ir + W_hr h + b_hr)`, `z = s(W_iz x + b_iz + W_hz h + b_hz)`,
/// `n = tanh(W_in x + b_in + r * (W_hn h + b_hn))`, `h' = (1 - z) * n + z * h`.
#[derive(Debug, Clone)]
pub struct Gru {
    pub weight_ih: DMatrix<f32>,
    pub weight_hh: DMatrix<f32>,
    pub bias_ih: DVector<f32>,
    pub bias_hh: DVector<f32>,
}

impl Gru {
    pub fn hidden(&self) -> usize {
        self.weight_hh.ncols()
    }

    /// Input projections `W_ih x + b_ih` (`3H x B`).
    pub fn project_input(&self, x: &DMatrix<f32>) -> DMatrix<f32> {
        let mut gi = &self.weight_ih * x;
        for mut col in gi.column_iter_mut() {
            col += &self.bias_ih;
        }
        gi
    }

    /// One step from the input projection `gi` (`3H x B`), updating `h` (`H x B`) in place. `gh` is a
    /// scratch buffer of `3H x B`.
    pub fn step(&self, gi: &DMatrix<f32>, h: &mut DMatrix<f32>, gh: &mut DMatrix<f32>) {
        let hs = self.hidden();
        gh.gemm(1.0, &self.weight_hh, h, 0.0);
        for b in 0..h.ncols() {
            let gi = gi.column(b);
            let gh = gh.column(b);
            let mut hc = h.column_mut(b);
            for j in 0..hs {
                let r = sigmoid(gi[j] + gh[j] + self.bias_hh[j]);
                let z = sigmoid(gi[hs + j] + gh[hs + j] + self.bias_hh[hs + j]);
                let n = (gi[2 * hs + j] + r * (gh[2 * hs + j] + self.bias_hh[2 * hs + j])).tanh();
                hc[j] = (1.0 - z) * n + z * hc[j];
            }
        }
    }

    /// Runs the sequence `xs` (each `I x B`) from state `h0`, returning every hidden state.
    pub fn forward_sequence(&self, xs: &[DMatrix<f32>], h0: DMatrix<f32>) -> Vec<DMatrix<f32>> {
        let mut h = h0;
        let mut gh = DMatrix::zeros(3 * self.hidden(), h.ncols());
        let mut out = Vec::with_capacity(xs.len());
        for x in xs {
            let gi = self.project_input(x);
            self.step(&gi, &mut h, &mut gh);
            out.push(h.clone());
        }
        out
    }
}
