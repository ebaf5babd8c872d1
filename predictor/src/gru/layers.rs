//! PyTorch-compatible layers (f32 weights in nalgebra matrices, column-major). Inference runs in
//! `kernels`; the batched matrix forms here (batches are matrix columns: an input of `I` features for `B`
//! samples is an `I x B` matrix) are the tests' independent formulation of the same layers.

use nalgebra::{DMatrix, DVector};

use super::kernels::madd;

/// `tanh` as a 13/6 rational function on [-7.9, 7.9] (Eigen's `generic_fast_tanh_float`; within 5e-7 of
/// `f32::tanh`, tested). Unlike libm's `tanhf` it has no branches or calls, so the gate loops vectorise.
/// The gates are most of a forward pass, and their chains of dependent operations are what they wait
/// on: the polynomials go by Estrin's scheme (powers `x^2`, `x^4`, `x^8` and independent pairs of terms;
/// with FMA a depth of 4 instead of Horner's 7), each step fused where the compilation has FMA.
#[inline(always)]
pub(crate) fn fast_tanh<const FMA: bool>(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    let low = madd::<FMA>(x4, madd::<FMA>(x2, A7, A5), madd::<FMA>(x2, A3, A1));
    let high = madd::<FMA>(x4, A13, madd::<FMA>(x2, A11, A9));
    let p = madd::<FMA>(x8, high, low);
    let q = madd::<FMA>(x4, madd::<FMA>(x2, B6, B4), madd::<FMA>(x2, B2, B0));
    x * p / q
}

/// The logistic function through [`fast_tanh`].
#[inline(always)]
pub(crate) fn sigmoid<const FMA: bool>(x: f32) -> f32 {
    madd::<FMA>(0.5, fast_tanh::<FMA>(0.5 * x), 0.5)
}

/// `nn.Linear`: `y = W x + b`, `W` is `[out, in]`.
#[derive(Debug, Clone)]
pub struct Linear {
    pub weight: DMatrix<f32>,
    pub bias: DVector<f32>,
    /// `W` row by row (each output's weights contiguous): layers with fewer outputs than a vector's lanes
    /// run as dot products over it rather than as column updates.
    weight_rows: Vec<f32>,
}

impl Linear {
    pub fn new(weight: DMatrix<f32>, bias: DVector<f32>) -> Self {
        let weight_rows = weight.transpose().as_slice().to_vec();
        Self { weight, bias, weight_rows }
    }

    /// `W` in row-major order.
    pub(crate) fn weight_rows(&self) -> &[f32] {
        &self.weight_rows
    }

    #[cfg(test)]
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
    pub(crate) const EPS: f32 = 1e-5;

    #[cfg(test)]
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

    #[cfg(test)]
    /// Input projections `W_ih x + b_ih` (`3H x B`).
    pub fn project_input(&self, x: &DMatrix<f32>) -> DMatrix<f32> {
        let mut gi = &self.weight_ih * x;
        for mut col in gi.column_iter_mut() {
            col += &self.bias_ih;
        }
        gi
    }

    #[cfg(test)]
    /// One step from the input projection `gi` (`3H x B`), updating `h` (`H x B`) in place. `gh` is a
    /// scratch buffer of `3H x B`.
    pub fn step(&self, gi: &DMatrix<f32>, h: &mut DMatrix<f32>, gh: &mut DMatrix<f32>) {
        let hs = self.hidden();
        gh.gemm(1.0, &self.weight_hh, h, 0.0);
        let (b_hr, rest) = self.bias_hh.as_slice().split_at(hs);
        let (b_hz, b_hn) = rest.split_at(hs);
        // Columns are contiguous (column-major): one sample's gates are three consecutive runs of `hs`.
        for ((gi, gh), h) in gi
            .as_slice()
            .chunks_exact(3 * hs)
            .zip(gh.as_slice().chunks_exact(3 * hs))
            .zip(h.as_mut_slice().chunks_exact_mut(hs))
        {
            let (gi_r, gi) = gi.split_at(hs);
            let (gi_z, gi_n) = gi.split_at(hs);
            let (gh_r, gh) = gh.split_at(hs);
            let (gh_z, gh_n) = gh.split_at(hs);
            for j in 0..hs {
                let r = sigmoid::<false>(gi_r[j] + gh_r[j] + b_hr[j]);
                let z = sigmoid::<false>(gi_z[j] + gh_z[j] + b_hz[j]);
                let n = fast_tanh::<false>(gi_n[j] + r * (gh_n[j] + b_hn[j]));
                h[j] = (1.0 - z) * n + z * h[j];
            }
        }
    }

    #[cfg(test)]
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

#[cfg(test)]
mod tests {
    use super::fast_tanh;

    #[test]
    fn fast_tanh_is_within_5e_7_of_tanh_with_and_without_fused_steps() {
        let xs = || (-200_000..=200_000).map(|i| i as f32 * 1e-4);
        let worst = |tanh: fn(f32) -> f32| xs().map(|x| (tanh(x) - x.tanh()).abs()).fold(0.0, f32::max);
        for tanh in [fast_tanh::<false>, fast_tanh::<true>] {
            assert!(worst(tanh) < 5e-7, "{}", worst(tanh));
            assert_eq!(tanh(100.0), tanh(7.905_311));
            assert!((tanh(100.0) - 1.0).abs() < 1e-6);
        }
    }
}
