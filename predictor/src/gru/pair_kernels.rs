//! The encoder-decoder's forward pass for two samples at once (a prediction's history and its mirror
//! image), so that each weight column is loaded once for both and one sample's gates overlap the other's
//! products. Row blocks hold both samples' accumulators in registers: 96 rows on AVX-512 (12 of its 32
//! registers per sample), 48 on AVX2 (6 of its 16 per sample, leaving room for the column and the two
//! broadcasts). The paper stack, and the portable path, run the pair as two single passes (`kernels`).
//! Per sample the operations are those of the single pass, in the same order: the results are bit for
//! bit the same.

use super::kernels::{gates, linear, madd, with_scratch, KernelPath};
use super::layers::{Gru, Linear};
use super::network::Network;

impl Network {
    /// [`forward_sample`](Self::forward_sample) of two samples.
    pub fn forward_pair(&self, path: KernelPath, inputs: [&[f32]; 2], out: [&mut [f32]; 2]) {
        #[cfg(target_arch = "x86_64")]
        if let (KernelPath::Avx512 | KernelPath::Avx2Fma, Network::Seq2seq { encoder, decoder, head }) = (path, self) {
            let len = self.scratch_len();
            with_scratch(2 * len, |scratch| {
                let (a, b) = scratch.split_at_mut(len);
                // SAFETY: a path is only ever chosen where the CPU reports its features
                // (`KernelPath::detect` and `available`).
                unsafe {
                    if path == KernelPath::Avx512 {
                        seq2seq_pair_avx512(encoder, decoder, head, inputs, out, [a, b])
                    } else {
                        seq2seq_pair_avx2_fma(encoder, decoder, head, inputs, out, [a, b])
                    }
                }
            });
            return;
        }
        let [first, second] = out;
        self.forward_sample(path, inputs[0], first);
        self.forward_sample(path, inputs[1], second);
    }
}

/// The encoder-decoder of `kernels::forward` for both samples, step by step, compiled for AVX-512.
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
    seq2seq_pair::<96>(encoder, decoder, head, inputs, out, scratch)
}

/// [`seq2seq_pair_avx512`] compiled for AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn seq2seq_pair_avx2_fma(
    encoder: &Gru,
    decoder: &Gru,
    head: &Linear,
    inputs: [&[f32]; 2],
    out: [&mut [f32]; 2],
    scratch: [&mut [f32]; 2],
) {
    seq2seq_pair::<48>(encoder, decoder, head, inputs, out, scratch)
}

/// Both samples' pass in row blocks of `WIDE` rows (then 8, then 1).
#[inline(always)]
fn seq2seq_pair<const WIDE: usize>(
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
        affine_pair::<FMA, WIDE>(eih, ebih, [xa, xb], [&mut *gia, &mut *gib]);
        affine_pair::<FMA, WIDE>(ehh, ebhh, [&*ha, &*hb], [&mut *gha, &mut *ghb]);
        gates::<FMA>(gia, gha, ha);
        gates::<FMA>(gib, ghb, hb);
    }
    // The decoder's input is the encoder's final state at every step: project it once.
    affine_pair::<FMA, WIDE>(
        decoder.weight_ih.as_slice(),
        decoder.bias_ih.as_slice(),
        [&*ha, &*hb],
        [&mut *ca, &mut *cb],
    );
    let (dhh, dbhh) = (decoder.weight_hh.as_slice(), decoder.bias_hh.as_slice());
    let [out_a, out_b] = out;
    for (oa, ob) in out_a.chunks_exact_mut(2).zip(out_b.chunks_exact_mut(2)) {
        affine_pair::<FMA, WIDE>(dhh, dbhh, [&*ha, &*hb], [&mut *gha, &mut *ghb]);
        gates::<FMA>(ca, gha, ha);
        gates::<FMA>(cb, ghb, hb);
        linear::<FMA>(head, ha, oa);
        linear::<FMA>(head, hb, ob);
    }
}

/// `acc[i] = bias + W x[i]` for both samples, in row blocks of `WIDE`, 8 and 1 rows.
#[inline(always)]
fn affine_pair<const FMA: bool, const WIDE: usize>(weight: &[f32], bias: &[f32], x: [&[f32]; 2], acc: [&mut [f32]; 2]) {
    let [a, b] = acc;
    let (rows, mut start) = (a.len(), 0);
    while rows - start >= WIDE {
        affine_block_pair::<FMA, WIDE>(weight, bias, x, [&mut *a, &mut *b], start);
        start += WIDE;
    }
    while rows - start >= 8 {
        affine_block_pair::<FMA, 8>(weight, bias, x, [&mut *a, &mut *b], start);
        start += 8;
    }
    while rows - start >= 1 {
        affine_block_pair::<FMA, 1>(weight, bias, x, [&mut *a, &mut *b], start);
        start += 1;
    }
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

    use crate::gru::config::GruConfig;
    use crate::gru::kernels::tests::random_network;
    use crate::gru::kernels::KernelPath;
    use crate::gru::network::Network;
    use crate::GruPredictor;

    #[test]
    fn a_pair_computes_bit_for_bit_what_two_single_passes_compute_on_every_path() {
        // The shipped model (3H = 96: two 48-row blocks on AVX2) and random ones whose 3H = 60 and 150
        // also take the 8- and 1-row blocks.
        let shipped = GruPredictor::shipped();
        let configs = [GruConfig::seq2seq(20), GruConfig::seq2seq(50).with_lane_offset_input()];
        let mut networks: Vec<(Network, GruConfig)> =
            configs.into_iter().enumerate().map(|(seed, c)| (random_network(&c, seed as u64), c)).collect();
        networks.push((shipped.network().clone(), shipped.config().clone()));
        for (network, config) in &networks {
            let len = config.history_len * config.feature_count();
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let inputs: Vec<Vec<f32>> =
                (0..2).map(|_| (0..len).map(|_| rng.random_range(-3.0..3.0)).collect()).collect();
            let steps = 2 * network.output_steps(config.history_len, config.future_len);
            for path in KernelPath::available() {
                let (mut a, mut b) = (vec![0.0; steps], vec![0.0; steps]);
                network.forward_pair(path, [&inputs[0], &inputs[1]], [&mut a, &mut b]);
                for (sample, paired) in inputs.iter().zip([&a, &b]) {
                    let mut single = vec![0.0; steps];
                    network.forward_sample(path, sample, &mut single);
                    assert_eq!(&single, paired, "hidden {} {path:?}", config.hidden);
                }
            }
        }
    }
}
