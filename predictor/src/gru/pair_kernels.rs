//! The encoder-decoder's forward pass for two samples at once (a prediction's history and its mirror
//! image), on AVX-512: its 32 registers hold both samples' accumulators of a 96-row product, so each
//! weight column is loaded once for both and one sample's gates overlap the other's products. With
//! AVX2's 16 registers the pair spills, so there, and for the paper stack, the pair runs as two single
//! passes (`kernels`). Per sample the operations are those of the single pass, in the same order: the
//! results are bit for bit the same.

use super::kernels::{for_row_blocks, gates, linear, madd, with_scratch, KernelPath};
use super::layers::{Gru, Linear};
use super::network::Network;

impl Network {
    /// [`forward_sample`](Self::forward_sample) of two samples.
    pub fn forward_pair(&self, path: KernelPath, inputs: [&[f32]; 2], out: [&mut [f32]; 2]) {
        #[cfg(target_arch = "x86_64")]
        if let (KernelPath::Avx512, Network::Seq2seq { encoder, decoder, head }) = (path, self) {
            let len = self.scratch_len();
            with_scratch(2 * len, |scratch| {
                let (a, b) = scratch.split_at_mut(len);
                // SAFETY: `Avx512` is only ever chosen where the CPU reports it (`KernelPath::detect`
                // and `available`).
                unsafe { seq2seq_pair_avx512(encoder, decoder, head, inputs, out, [a, b]) }
            });
            return;
        }
        let [first, second] = out;
        self.forward_sample(path, inputs[0], first);
        self.forward_sample(path, inputs[1], second);
    }
}

/// The encoder-decoder of `kernels::forward` for both samples, step by step, compiled for AVX-512 (the
/// only path that pairs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn seq2seq_pair_avx512(
    encoder: &Gru,
    decoder: &Gru,
    head: &Linear,
    inputs: [&[f32]; 2],
    out: [&mut [f32]; 2],
    scratch: [&mut [f32]; 2],
) {
    const FMA: bool = true;
    let hs = encoder.hidden();
    let nf = encoder.weight_ih.ncols();
    // Per sample: the state, input and hidden projections, and the decoder's constant input projection.
    let [(ha, gia, gha, ca), (hb, gib, ghb, cb)] = scratch.map(|s| {
        let (h, rest) = s.split_at_mut(hs);
        let (gi, rest) = rest.split_at_mut(3 * hs);
        let (gh, rest) = rest.split_at_mut(3 * hs);
        (h, gi, gh, &mut rest[..3 * decoder.hidden()])
    });
    ha.fill(0.0);
    hb.fill(0.0);
    let (eih, ebih) = (encoder.weight_ih.as_slice(), encoder.bias_ih.as_slice());
    let (ehh, ebhh) = (encoder.weight_hh.as_slice(), encoder.bias_hh.as_slice());
    for (xa, xb) in inputs[0].chunks_exact(nf).zip(inputs[1].chunks_exact(nf)) {
        affine_pair::<FMA>(eih, ebih, [xa, xb], [&mut *gia, &mut *gib]);
        affine_pair::<FMA>(ehh, ebhh, [&*ha, &*hb], [&mut *gha, &mut *ghb]);
        gates::<FMA>(gia, gha, ha);
        gates::<FMA>(gib, ghb, hb);
    }
    // The decoder's input is the encoder's final state at every step: project it once.
    affine_pair::<FMA>(decoder.weight_ih.as_slice(), decoder.bias_ih.as_slice(), [&*ha, &*hb], [&mut *ca, &mut *cb]);
    let (dhh, dbhh) = (decoder.weight_hh.as_slice(), decoder.bias_hh.as_slice());
    let [out_a, out_b] = out;
    for (oa, ob) in out_a.chunks_exact_mut(2).zip(out_b.chunks_exact_mut(2)) {
        affine_pair::<FMA>(dhh, dbhh, [&*ha, &*hb], [&mut *gha, &mut *ghb]);
        gates::<FMA>(ca, gha, ha);
        gates::<FMA>(cb, ghb, hb);
        linear::<FMA>(head, ha, oa);
        linear::<FMA>(head, hb, ob);
    }
}

/// `acc[i] = bias + W x[i]` for both samples, in the row blocks of `kernels::affine`.
#[inline(always)]
fn affine_pair<const FMA: bool>(weight: &[f32], bias: &[f32], x: [&[f32]; 2], acc: [&mut [f32]; 2]) {
    let [a, b] = acc;
    for_row_blocks!(a.len(), start => affine_block_pair::<FMA>(weight, bias, x, [&mut *a, &mut *b], start));
}

/// Rows `start..start + N` of [`affine_pair`]: each weight column loaded once for both accumulators.
#[inline(always)]
fn affine_block_pair<const FMA: bool, const N: usize>(
    weight: &[f32],
    bias: &[f32],
    x: [&[f32]; 2],
    acc: [&mut [f32]; 2],
    start: usize,
) {
    let rows = acc[0].len();
    let mut first = [0.0_f32; N];
    let mut second = [0.0_f32; N];
    first.copy_from_slice(&bias[start..start + N]);
    second.copy_from_slice(&bias[start..start + N]);
    for ((column, &xa), &xb) in weight.chunks_exact(rows).zip(x[0]).zip(x[1]) {
        let column: &[f32; N] = column[start..start + N].try_into().expect("N rows from start");
        for ((p, q), &w) in first.iter_mut().zip(second.iter_mut()).zip(column) {
            *p = madd::<FMA>(w, xa, *p);
            *q = madd::<FMA>(w, xb, *q);
        }
    }
    let [a, b] = acc;
    a[start..start + N].copy_from_slice(&first);
    b[start..start + N].copy_from_slice(&second);
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use crate::gru::kernels::KernelPath;
    use crate::GruPredictor;

    #[test]
    fn a_pair_computes_bit_for_bit_what_two_single_passes_compute_on_every_path() {
        let gru = GruPredictor::shipped();
        let (network, config) = (gru.network(), gru.config());
        let len = config.history_len * config.feature_count();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let inputs: Vec<Vec<f32>> = (0..2).map(|_| (0..len).map(|_| rng.random_range(-3.0..3.0)).collect()).collect();
        let steps = 2 * network.output_steps(config.history_len, config.future_len);
        for path in KernelPath::available() {
            let (mut a, mut b) = (vec![0.0; steps], vec![0.0; steps]);
            network.forward_pair(path, [&inputs[0], &inputs[1]], [&mut a, &mut b]);
            for (sample, paired) in inputs.iter().zip([&a, &b]) {
                let mut single = vec![0.0; steps];
                network.forward_sample(path, sample, &mut single);
                assert_eq!(&single, paired, "{path:?}");
            }
        }
    }
}
