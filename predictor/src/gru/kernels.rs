//! The networks' forward pass for one sample, in fused loops over flat slices, compiled three times: for
//! AVX-512, for AVX2 + FMA (the widest the CPU reports is chosen at run time) and portably. The batched
//! nalgebra formulation in `network::reference` is the test oracle of all three.
//!
//! Why per sample: a prediction is a chain of small matrix-vector products (`3H x H` with `H` = 32 for the
//! shipped model), whose weights stay in L1 between samples; a GEMM over a batch of two (a history and its
//! mirror image) buys nothing but its set-up. Each product runs in axpy form over the weight matrix's
//! columns (nalgebra stores them contiguously), so the output rows are the vector lanes and no horizontal
//! sums are needed; the gate nonlinearities run in the same pass as the hidden-to-hidden product. AVX-512
//! halves the instructions of every product and gate loop (16 lanes).

use std::cell::RefCell;

use super::layers::{fast_tanh, sigmoid, Gru, LayerNorm, Linear};
use super::network::Network;

/// Which compilation of the kernels a call uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelPath {
    /// AVX-512 (foundation) with AVX2 and FMA.
    Avx512,
    /// AVX2 and FMA (x86-64 CPUs that report both at run time).
    Avx2Fma,
    /// Whatever the build's target allows (SSE2 on a default x86-64 build).
    Portable,
}

impl KernelPath {
    /// The path's name, as in benchmark files: `avx2_fma` or `portable`.
    pub fn as_str(self) -> &'static str {
        match self {
            KernelPath::Avx512 => "avx512",
            KernelPath::Avx2Fma => "avx2_fma",
            KernelPath::Portable => "portable",
        }
    }

    /// The fastest path this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("fma") {
                return if has!("avx512f") { KernelPath::Avx512 } else { KernelPath::Avx2Fma };
            }
        }
        KernelPath::Portable
    }

    /// Every path this CPU can run, the portable one first.
    pub fn available() -> Vec<Self> {
        let widest = Self::detect();
        [KernelPath::Portable, KernelPath::Avx2Fma, KernelPath::Avx512]
            .into_iter()
            .filter(|&p| p == KernelPath::Portable || widest == KernelPath::Avx512 || p == widest)
            .collect()
    }
}

/// Scratch memory of one thread's forward passes: sized on first use, reused by every later call.
#[derive(Default)]
struct Scratch {
    values: Vec<f32>,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// `work` on this thread's scratch, at least `len` values long.
pub(super) fn with_scratch<R>(len: usize, work: impl FnOnce(&mut [f32]) -> R) -> R {
    SCRATCH.with(|scratch| {
        let values = &mut scratch.borrow_mut().values;
        if values.len() < len {
            values.resize(len, 0.0);
        }
        work(&mut values[..len])
    })
}

impl Network {
    /// The normalised outputs (`steps x 2`, flat into `out`) for one sample's normalised inputs (`steps x
    /// features`, flat, time-major) on `path`; `out` has 2 entries per output step
    /// ([`output_steps`](Self::output_steps)).
    pub fn forward_sample(&self, path: KernelPath, inputs: &[f32], out: &mut [f32]) {
        with_scratch(self.scratch_len(), |scratch| {
            match path {
                // SAFETY: a path is only ever chosen where the CPU reports its features
                // (`KernelPath::detect` and `available`, which the tests use too).
                #[cfg(target_arch = "x86_64")]
                KernelPath::Avx512 => unsafe { forward_avx512(self, inputs, out, scratch) },
                #[cfg(target_arch = "x86_64")]
                KernelPath::Avx2Fma => unsafe { forward_avx2_fma(self, inputs, out, scratch) },
                _ => forward::<false>(self, inputs, out, scratch),
            }
        });
    }

    /// Output steps of a forward pass over `input_steps` steps that must predict `future_len` points.
    pub fn output_steps(&self, input_steps: usize, future_len: usize) -> usize {
        match self {
            Network::Paper { .. } => input_steps,
            Network::Seq2seq { .. } => future_len,
        }
    }

    pub(super) fn scratch_len(&self) -> usize {
        match self {
            // Per GRU: its state, input projection and hidden projection (1 + 3 + 3 times hidden); fc1's output.
            Network::Paper { gru1, fc1, gru2, .. } => 7 * gru1.hidden() + fc1.bias.len() + 7 * gru2.hidden(),
            // The shared state, input and hidden projections, and the decoder's constant input projection.
            Network::Seq2seq { encoder, decoder, .. } => 7 * encoder.hidden() + 3 * decoder.hidden(),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_avx2_fma(network: &Network, inputs: &[f32], out: &mut [f32], scratch: &mut [f32]) {
    forward::<true>(network, inputs, out, scratch)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn forward_avx512(network: &Network, inputs: &[f32], out: &mut [f32], scratch: &mut [f32]) {
    forward::<true>(network, inputs, out, scratch)
}

/// `a * b + c`, fused where the compilation has FMA.
#[inline(always)]
pub(super) fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// Calls `block::<FMA, N>(args..)` over consecutive row blocks of `rows` rows from `start`, each of the
/// largest `N` of 96, 32, 8 and 1 that fits: the blocks of every product (single samples and pairs). A
/// macro, so that every block size stays a constant the compiler unrolls for.
macro_rules! for_row_blocks {
    ($rows:expr, $start:ident => $block:ident::<$fma:ident>($($arg:expr),*)) => {{
        let rows = $rows;
        let mut $start = 0;
        while rows - $start >= 96 {
            $block::<$fma, 96>($($arg),*);
            $start += 96;
        }
        while rows - $start >= 32 {
            $block::<$fma, 32>($($arg),*);
            $start += 32;
        }
        while rows - $start >= 8 {
            $block::<$fma, 8>($($arg),*);
            $start += 8;
        }
        while rows - $start >= 1 {
            $block::<$fma, 1>($($arg),*);
            $start += 1;
        }
    }};
}

/// `acc = bias + W x` for a column-major `W` of `acc.len()` rows (columns contiguous: the axpy form). Rows
/// go in blocks whose accumulators stay in registers over all columns: 96 rows (12 AVX2 registers, enough
/// independent chains to keep both FMA ports busy), then 32, then 8, then one at a time.
#[inline(always)]
fn affine<const FMA: bool>(weight: &[f32], bias: &[f32], x: &[f32], acc: &mut [f32]) {
    for_row_blocks!(acc.len(), start => affine_block::<FMA>(weight, bias, x, acc, start));
}

/// Rows `start..start + N` of [`affine`].
#[inline(always)]
fn affine_block<const FMA: bool, const N: usize>(
    weight: &[f32],
    bias: &[f32],
    x: &[f32],
    acc: &mut [f32],
    start: usize,
) {
    let rows = acc.len();
    let mut block = [0.0_f32; N];
    block.copy_from_slice(&bias[start..start + N]);
    for (column, &xk) in weight.chunks_exact(rows).zip(x) {
        let column: &[f32; N] = column[start..start + N].try_into().expect("N rows from start");
        for (a, &w) in block.iter_mut().zip(column) {
            *a = madd::<FMA>(w, xk, *a);
        }
    }
    acc[start..start + N].copy_from_slice(&block);
}

/// A linear layer: column updates ([`affine`]) for wide outputs, dot products over its rows for narrow
/// ones (the 2-output heads), whose column updates would be one long dependency chain per output.
#[inline(always)]
pub(super) fn linear<const FMA: bool>(layer: &Linear, x: &[f32], out: &mut [f32]) {
    if out.len() >= 8 {
        affine::<FMA>(layer.weight.as_slice(), layer.bias.as_slice(), x, out);
        return;
    }
    for ((o, row), &b) in out.iter_mut().zip(layer.weight_rows().chunks_exact(x.len())).zip(layer.bias.iter()) {
        *o = b + dot::<FMA>(row, x);
    }
}

/// `a . b` in 16 independent lanes (so that the sum is no single chain), reduced at the end.
#[inline(always)]
fn dot<const FMA: bool>(a: &[f32], b: &[f32]) -> f32 {
    const LANES: usize = 16;
    let mut lanes = [0.0_f32; LANES];
    let (a_chunks, b_chunks) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
    let tail: f32 = a_chunks.remainder().iter().zip(b_chunks.remainder()).map(|(x, y)| x * y).sum();
    for (ac, bc) in a_chunks.zip(b_chunks) {
        for ((l, &x), &y) in lanes.iter_mut().zip(ac).zip(bc) {
            *l = madd::<FMA>(x, y, *l);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// One GRU step from the input projection `gi` (`W_ih x + b_ih`, `3H`), updating `h` (`H`) in place;
/// `gh` (`3H`) is scratch. PyTorch's gate order and formula (see [`Gru`]).
#[inline(always)]
fn gru_step<const FMA: bool>(gru: &Gru, gi: &[f32], h: &mut [f32], gh: &mut [f32]) {
    affine::<FMA>(gru.weight_hh.as_slice(), gru.bias_hh.as_slice(), h, gh);
    gates::<FMA>(gi, gh, h);
}

/// The gates of a GRU step from its input and hidden projections `gi`, `gh` (`3H` each), updating `h`.
#[inline(always)]
pub(super) fn gates<const FMA: bool>(gi: &[f32], gh: &[f32], h: &mut [f32]) {
    let hs = h.len();
    let (gi_r, gi) = gi.split_at(hs);
    let (gi_z, gi_n) = gi.split_at(hs);
    let (gh_r, gh) = gh.split_at(hs);
    let (gh_z, gh_n) = gh.split_at(hs);
    let inputs = gi_r.iter().zip(gi_z).zip(gi_n);
    let hidden = gh_r.iter().zip(gh_z).zip(gh_n);
    for (h, (((&ir, &iz), &in_), ((&hr, &hz), &hn))) in h.iter_mut().zip(inputs.zip(hidden)) {
        let r = sigmoid::<FMA>(ir + hr);
        let z = sigmoid::<FMA>(iz + hz);
        let n = fast_tanh::<FMA>(madd::<FMA>(r, hn, in_));
        *h = madd::<FMA>(z, *h - n, n);
    }
}

#[inline(always)]
fn layer_norm(norm: &LayerNorm, x: &mut [f32]) {
    let n = x.len() as f32;
    let mean = x.iter().sum::<f32>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / n;
    let inv = 1.0 / (var + LayerNorm::EPS).sqrt();
    for ((v, w), b) in x.iter_mut().zip(norm.weight.iter()).zip(norm.bias.iter()) {
        *v = (*v - mean) * inv * w + b;
    }
}

#[inline(always)]
fn forward<const FMA: bool>(network: &Network, inputs: &[f32], out: &mut [f32], scratch: &mut [f32]) {
    match network {
        Network::Paper { gru1, norm1, fc1, gru2, fc2 } => {
            let (h1s, h2s, fs) = (gru1.hidden(), gru2.hidden(), fc1.bias.len());
            let nf = gru1.weight_ih.ncols();
            let (h1, rest) = scratch.split_at_mut(h1s);
            let (gi1, rest) = rest.split_at_mut(3 * h1s);
            let (gh1, rest) = rest.split_at_mut(3 * h1s);
            let (features, rest) = rest.split_at_mut(fs);
            let (h2, rest) = rest.split_at_mut(h2s);
            let (gi2, rest) = rest.split_at_mut(3 * h2s);
            let (gh2, _) = rest.split_at_mut(3 * h2s);
            h1.fill(0.0);
            h2.fill(0.0);
            for (x, o) in inputs.chunks_exact(nf).zip(out.chunks_exact_mut(2)) {
                affine::<FMA>(gru1.weight_ih.as_slice(), gru1.bias_ih.as_slice(), x, gi1);
                gru_step::<FMA>(gru1, gi1, h1, gh1);
                // The layer norm reads h1 but must not change the recurrent state: normalise a copy.
                gh1[..h1s].copy_from_slice(h1);
                layer_norm(norm1, &mut gh1[..h1s]);
                linear::<FMA>(fc1, &gh1[..h1s], features);
                for f in features.iter_mut() {
                    *f = f.max(0.0);
                }
                affine::<FMA>(gru2.weight_ih.as_slice(), gru2.bias_ih.as_slice(), features, gi2);
                gru_step::<FMA>(gru2, gi2, h2, gh2);
                linear::<FMA>(fc2, h2, o);
            }
        }
        Network::Seq2seq { encoder, decoder, head } => {
            let hs = encoder.hidden();
            let nf = encoder.weight_ih.ncols();
            let (h, rest) = scratch.split_at_mut(hs);
            let (gi, rest) = rest.split_at_mut(3 * hs);
            let (gh, rest) = rest.split_at_mut(3 * hs);
            let (context, _) = rest.split_at_mut(3 * decoder.hidden());
            h.fill(0.0);
            for x in inputs.chunks_exact(nf) {
                affine::<FMA>(encoder.weight_ih.as_slice(), encoder.bias_ih.as_slice(), x, gi);
                gru_step::<FMA>(encoder, gi, h, gh);
            }
            // The decoder's input is the encoder's final state at every step: project it once.
            affine::<FMA>(decoder.weight_ih.as_slice(), decoder.bias_ih.as_slice(), h, context);
            for o in out.chunks_exact_mut(2) {
                gru_step::<FMA>(decoder, context, h, gh);
                linear::<FMA>(head, h, o);
            }
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use std::collections::HashMap;

    use nalgebra::DMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::KernelPath;
    use crate::gru::config::GruConfig;
    use crate::gru::network::{Network, TensorMap};
    use crate::GruPredictor;

    /// A network of `config`'s shapes with weights drawn uniformly from +-0.5 (large enough that the gates
    /// leave their linear range).
    pub(in crate::gru) fn random_network(config: &GruConfig, seed: u64) -> Network {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let tensors: HashMap<_, _> = config
            .tensor_shapes()
            .into_iter()
            .map(|(name, shape)| {
                let values = (0..shape.iter().product()).map(|_| rng.random_range(-0.5..0.5)).collect();
                (name, (shape, values))
            })
            .collect();
        Network::from_tensors(config, &TensorMap::new(config, tensors).expect("shapes from the config"))
    }

    /// Worst difference between the kernels on `path` and the batched matrix formulation, over `samples`
    /// random input sequences run as one reference batch.
    fn worst_difference(network: &Network, config: &GruConfig, path: KernelPath, samples: usize) -> f32 {
        let (m, nf) = (config.history_len, config.feature_count());
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let inputs: Vec<Vec<f32>> =
            (0..samples).map(|_| (0..m * nf).map(|_| rng.random_range(-3.0..3.0)).collect()).collect();
        let steps: Vec<DMatrix<f32>> =
            (0..m).map(|t| DMatrix::from_fn(nf, samples, |d, b| inputs[b][nf * t + d])).collect();
        let expected = network.forward(&steps, config.future_len);
        let mut out = vec![0.0; 2 * network.output_steps(m, config.future_len)];
        let mut worst = 0.0_f32;
        for (b, input) in inputs.iter().enumerate() {
            network.forward_sample(path, input, &mut out);
            for (k, o) in out.chunks_exact(2).enumerate() {
                worst = worst.max((o[0] - expected[k][(0, b)]).abs()).max((o[1] - expected[k][(1, b)]).abs());
            }
        }
        worst
    }

    #[test]
    fn every_kernel_path_matches_the_batched_formulation_for_both_architectures() {
        let configs = [GruConfig::paper(), GruConfig::seq2seq(32).with_lane_offset_input(), GruConfig::seq2seq(20)];
        for (seed, config) in configs.iter().enumerate() {
            let network = random_network(config, seed as u64);
            for path in KernelPath::available() {
                let worst = worst_difference(&network, config, path, 9);
                assert!(worst < 1e-5, "{:?} {path:?}: {worst}", config.architecture);
            }
        }
        let shipped = GruPredictor::shipped();
        for path in KernelPath::available() {
            let worst = worst_difference(shipped.network(), shipped.config(), path, 9);
            assert!(worst < 1e-5, "shipped {path:?}: {worst}");
        }
    }

    #[test]
    fn a_batch_predicts_what_each_history_predicts_alone() {
        let gru = GruPredictor::shipped();
        let lanes = crate::LaneLayout::default();
        let histories: Vec<Vec<[f64; 2]>> = (0..21)
            .map(|s| (0..30).map(|i| [1.5 * i as f64 + s as f64, 1.0 + 0.05 * (i * (s % 7)) as f64]).collect())
            .collect();
        let refs: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
        // On one thread, so that the batch runs as one (a pool splits it, into single histories on a
        // machine of 21 cores or more).
        let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a pool");
        let batch = one_thread.install(|| gru.predict_batch(&refs, Some(&lanes))).expect("valid histories");
        for (history, together) in refs.iter().zip(&batch) {
            let alone = gru.predict_batch(&[history], Some(&lanes)).expect("a valid history");
            let worst = together
                .iter()
                .zip(&alone[0])
                .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
                .fold(0.0, f64::max);
            assert!(worst == 0.0, "{worst} m");
        }
    }

    #[test]
    fn the_run_time_choice_and_the_portable_path_predict_alike() {
        let gru = GruPredictor::shipped();
        assert_eq!(gru.kernel_path(), KernelPath::detect());
        let portable = gru.clone().with_kernel_path(KernelPath::Portable).expect("the portable path runs anywhere");
        let lanes = crate::LaneLayout::default();
        let histories: Vec<Vec<[f64; 2]>> = (0..5)
            .map(|s| (0..30).map(|i| [1.7 * i as f64 + s as f64, 2.625 + 0.02 * (i * s) as f64]).collect())
            .collect();
        let refs: Vec<&[[f64; 2]]> = histories.iter().map(|h| h.as_slice()).collect();
        let expected = portable.predict_batch(&refs, Some(&lanes)).expect("valid histories");
        for path in KernelPath::available() {
            let model = gru.clone().with_kernel_path(path).expect("an available path");
            let a = model.predict_batch(&refs, Some(&lanes)).expect("valid histories");
            let worst = a
                .iter()
                .flatten()
                .zip(expected.iter().flatten())
                .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
                .fold(0.0, f64::max);
            // The predicted points lie up to ~60 m from the last observed one, a sum in f32 resolved to
            // 4e-6 m; the networks' outputs themselves agree to 1e-5 (the test above).
            assert!(worst < 2e-5, "{path:?}: {worst} m");
        }
    }
}
