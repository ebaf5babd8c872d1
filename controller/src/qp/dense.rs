//! In-place dense kernels for the condensed backend's small symmetric systems (`n = 2N` unknowns):
//! a Cholesky factor and its triangular solves on column-major buffers allocated once, so a solve
//! allocates nothing (nalgebra's decompositions take their matrix by value), and dot products.

/// The Cholesky factor `L` (`A = L L'`) of an `n x n` symmetric positive definite matrix, in a buffer
/// allocated once.
///
/// Its solves divide by the diagonal and sum in a fixed order: the closed loops (and with them the
/// recorded training data of the shipped predictor, whose digest a test checks) depend on these bits.
#[derive(Debug, Clone)]
pub(crate) struct CholeskyFactor {
    n: usize,
    /// The matrix to factor, then `L`, in the lower triangle (column-major, leading dimension `n`).
    lower: Vec<f64>,
}

impl CholeskyFactor {
    pub(crate) fn new(n: usize) -> Self {
        Self { n, lower: vec![0.0; n * n] }
    }

    /// The `n x n` column-major matrix [`factorise`](Self::factorise) factors (its lower triangle is read),
    /// to be filled in place.
    pub(crate) fn matrix_mut(&mut self) -> &mut [f64] {
        &mut self.lower
    }

    /// Overwrites the matrix with its factor. Returns `false` if it is not numerically positive definite
    /// (the factor is then unusable until the next successful call).
    pub(crate) fn factorise(&mut self) -> bool {
        let n = self.n;
        // Left-looking, column by column: column j -= L[j, k] * column k for k < j, then scaled by the
        // pivot. The rows of column j go in blocks whose entries stay in registers over every k; each
        // entry sees the same subtractions in the same order (k ascending) as in the axpy form, so the
        // factor is that form's bit for bit.
        for j in 0..n {
            let (done, rest) = self.lower.split_at_mut(j * n);
            let column = &mut rest[..n];
            let mut start = j;
            while start < n {
                start += match n - start {
                    8.. => subtract_earlier_columns::<8>(column, done, n, j, start),
                    4.. => subtract_earlier_columns::<4>(column, done, n, j, start),
                    2.. => subtract_earlier_columns::<2>(column, done, n, j, start),
                    _ => subtract_earlier_columns::<1>(column, done, n, j, start),
                };
            }
            let d = column[j];
            if !(d > 0.0) || !d.is_finite() {
                return false;
            }
            let d = d.sqrt();
            column[j] = d;
            let inverse = 1.0 / d;
            for c in &mut column[j + 1..] {
                *c *= inverse;
            }
        }
        true
    }

    /// Solves `L y = b` in place.
    pub(crate) fn forward_substitute(&self, b: &mut [f64]) {
        self.forward_substitute_from(b, 0);
    }

    /// [`forward_substitute`](Self::forward_substitute) of a `b` whose entries before `first` are `+0.0`
    /// (a unit vector `e_first`, say): those entries of `y` are `+0.0` too and their terms change no other
    /// entry, so they are skipped.
    ///
    /// Column by column: once `y_k` is known, `l[i, k] y_k` is subtracted from every later entry (a
    /// contiguous axpy down column `k`). Each entry sees the same subtractions in the same order (`k`
    /// ascending) and the same final division as in the row-by-row form
    /// `y_i = (b_i - sum_k l[i, k] y_k) / l[i, i]`, so the result is that form's bit for bit.
    pub(crate) fn forward_substitute_from(&self, b: &mut [f64], first: usize) {
        for k in first..self.n {
            self.eliminate(b, k);
        }
    }

    /// Step `k` of a column-by-column forward substitution of `b`: `y_k = b_k / l[k, k]`, then
    /// `l[i, k] y_k` subtracted from every later entry.
    #[inline(always)]
    fn eliminate(&self, b: &mut [f64], k: usize) {
        let n = self.n;
        let column = &self.lower[k * n..(k + 1) * n];
        let y = b[k] / column[k];
        b[k] = y;
        for (entry, lik) in b[k + 1..n].iter_mut().zip(&column[k + 1..]) {
            *entry -= lik * y;
        }
    }

    /// [`forward_substitute_from`](Self::forward_substitute_from) of several columns of `buffer` (column
    /// `c` is `buffer[c * n..(c + 1) * n]`), each given as `(c, first)`, interleaved step by step: every
    /// column sees its own operations in its own order, so each result is the single solve's bit for
    /// bit, but the columns' chains of dependent operations overlap.
    pub(crate) fn forward_substitute_columns(&self, buffer: &mut [f64], columns: &[(usize, usize)]) {
        let n = self.n;
        for k in 0..n {
            for &(c, first) in columns {
                if k >= first {
                    self.eliminate(&mut buffer[c * n..(c + 1) * n], k);
                }
            }
        }
    }

    /// Solves `L' x = y` in place, row by row of `L'` (column by column of `L`, contiguous):
    /// `x_i = (y_i - sum_k l[k, i] x_k) / l[i, i]`, `k` ascending.
    pub(crate) fn backward_substitute(&self, y: &mut [f64]) {
        let n = self.n;
        for i in (0..n).rev() {
            let column = &self.lower[i * n..(i + 1) * n];
            let mut s = y[i];
            for k in i + 1..n {
                s -= column[k] * y[k];
            }
            y[i] = s / column[i];
        }
    }

    /// Solves `A x = b` in place.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        self.forward_substitute(b);
        self.backward_substitute(b);
    }
}

/// Rows `start..start + ROWS` of column `j` of a left-looking Cholesky step: `column[i] -= L[j, k] L[i, k]`
/// for every earlier column `k` of the factor `done` (leading dimension `n`) whose `L[j, k]` is not zero,
/// `k` ascending. Returns `ROWS`.
#[inline(always)]
fn subtract_earlier_columns<const ROWS: usize>(
    column: &mut [f64],
    done: &[f64],
    n: usize,
    j: usize,
    start: usize,
) -> usize {
    let block: &mut [f64; ROWS] = (&mut column[start..start + ROWS]).try_into().expect("ROWS rows from start");
    let mut entries = *block;
    for previous in done.chunks_exact(n) {
        let factor = previous[j];
        if factor != 0.0 {
            for (entry, p) in entries.iter_mut().zip(&previous[start..start + ROWS]) {
                *entry -= factor * p;
            }
        }
    }
    *block = entries;
    ROWS
}

/// `a += weight * g g'` on the lower triangle of the leading `len x len` block of the `n x n` matrix `a`
/// (`g` is zero beyond `len`).
pub(crate) fn add_rank_one_lower(a: &mut [f64], n: usize, weight: f64, g: &[f64], len: usize) {
    let g = &g[..len];
    for (j, &gj) in g.iter().enumerate() {
        let wj = weight * gj;
        if wj == 0.0 {
            continue;
        }
        for (c, gi) in a[j * n + j..j * n + len].iter_mut().zip(&g[j..]) {
            *c += wj * gi;
        }
    }
}

/// `g[..len] . x[..len]`.
pub(crate) fn dot(g: &[f64], x: &[f64], len: usize) -> f64 {
    g[..len].iter().zip(&x[..len]).map(|(a, b)| a * b).sum()
}

/// [`dot`] of four vectors with `x` (every slice of one length), in the same order each, so the values are
/// `dot`'s bit for bit; the four chains of additions run side by side instead of one after another (a dot
/// of 20 terms waits on 20 dependent additions).
pub(crate) fn dot4(v: [&[f64]; 4], x: &[f64]) -> [f64; 4] {
    let len = x.len();
    let v = v.map(|v| &v[..len]);
    // `Iterator::sum` folds from -0.0.
    let mut sums = [-0.0; 4];
    for (c, &xc) in x.iter().enumerate() {
        for (sum, vj) in sums.iter_mut().zip(&v) {
            *sum += vj[c] * xc;
        }
    }
    sums
}

/// `out[j] = vector(j)[..len(j)] . x[..len(j)]` for `j < out.len()`: [`dot`]'s values, four at a time
/// ([`dot4`]) over the longest of the four. A vector must be zero beyond its length: for a finite `x`
/// those products leave its sum as it was but for the sign of an exact zero, and a non-finite `x` there
/// makes it NaN, which fails every check downstream.
pub(crate) fn dots<'a>(vector: impl Fn(usize) -> &'a [f64], len: impl Fn(usize) -> usize, x: &[f64], out: &mut [f64]) {
    let done = out.len() / 4 * 4;
    for (b, block) in out.chunks_exact_mut(4).enumerate() {
        let j = 4 * b;
        let longest = (j..j + 4).map(&len).max().unwrap_or(0);
        block.copy_from_slice(&dot4([vector(j), vector(j + 1), vector(j + 2), vector(j + 3)], &x[..longest]));
    }
    for (j, value) in out.iter_mut().enumerate().skip(done) {
        *value = dot(vector(j), x, len(j));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// The factor of `spd` (column-major, `n x n`).
    fn factor_of(spd: &DMatrix<f64>) -> CholeskyFactor {
        let mut factor = CholeskyFactor::new(spd.nrows());
        factor.matrix_mut().copy_from_slice(spd.as_slice());
        assert!(factor.factorise());
        factor
    }

    #[test]
    fn cholesky_solve_matches_nalgebra_on_random_spd_matrices() {
        for n in [1, 7, 20] {
            let b = DMatrix::from_fn(n, n, |i, j| ((i * 31 + j * 17) % 11) as f64 / 5.0 - 1.0);
            let spd = &b * b.transpose() + DMatrix::identity(n, n);
            let rhs: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
            let mut x = rhs.clone();
            factor_of(&spd).solve(&mut x);
            let expected = spd.clone().cholesky().unwrap().solve(&nalgebra::DVector::from_vec(rhs.clone()));
            for i in 0..n {
                assert!((x[i] - expected[i]).abs() < 1e-12, "n {n}: {} vs {}", x[i], expected[i]);
            }
            // The backward solve alone, against nalgebra's L'.
            let l = spd.cholesky().unwrap().l();
            let mut y = rhs.clone();
            factor_of(&(&l * l.transpose())).backward_substitute(&mut y);
            let expected = l.transpose().solve_upper_triangular(&nalgebra::DVector::from_vec(rhs)).unwrap();
            for i in 0..n {
                assert!((y[i] - expected[i]).abs() < 1e-12, "n {n} backward: {} vs {}", y[i], expected[i]);
            }
        }
    }

    /// Values of mixed signs and magnitudes, so that a change of summation order would show in the bits.
    fn awkward(i: usize) -> f64 {
        let x = ((i * 7919 + 13) % 1009) as f64 / 1009.0 - 0.45;
        x * 10f64.powi((i % 7) as i32 - 3)
    }

    #[test]
    fn column_forward_substitution_is_the_row_form_bit_for_bit() {
        let n = 20;
        let b = DMatrix::from_fn(n, n, |i, j| awkward(i * n + j));
        let factor = factor_of(&(&b * b.transpose() + DMatrix::identity(n, n)));
        let l = &factor.lower;
        let row_form = |rhs: &[f64]| {
            let mut y = rhs.to_vec();
            for i in 0..n {
                let mut s = y[i];
                for k in 0..i {
                    s -= l[k * n + i] * y[k];
                }
                y[i] = s / l[i * n + i];
            }
            y
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let rhs: Vec<f64> = (0..n).map(|i| awkward(3 * i + 1)).collect();
        let mut y = rhs.clone();
        factor.forward_substitute(&mut y);
        assert_eq!(bits(&y), bits(&row_form(&rhs)));
        for first in [0, 1, 7, n - 1] {
            let mut unit = vec![0.0; n];
            unit[first] = 1.0;
            let expected = row_form(&unit);
            factor.forward_substitute_from(&mut unit, first);
            assert_eq!(bits(&unit), bits(&expected));
        }
    }

    #[test]
    fn the_blocked_factor_is_the_axpy_form_bit_for_bit() {
        // The axpy form: column j -= L[j, k] * column k (k ascending, skipped where L[j, k] is zero),
        // then the pivot's square root and the column scaled by its reciprocal.
        let axpy_form = |a: &[f64], n: usize| {
            let mut l = a.to_vec();
            for j in 0..n {
                for k in 0..j {
                    let factor = l[k * n + j];
                    if factor != 0.0 {
                        for i in j..n {
                            l[j * n + i] -= factor * l[k * n + i];
                        }
                    }
                }
                let d = l[j * n + j].sqrt();
                l[j * n + j] = d;
                let inverse = 1.0 / d;
                for i in j + 1..n {
                    l[j * n + i] *= inverse;
                }
            }
            l
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Every row-block size and remainder; a block-diagonal matrix makes exact zeros in L, whose
        // columns the factorisation skips (for finite values a skip and a subtraction of zero agree).
        for n in [1, 2, 3, 5, 8, 9, 15, 20, 23] {
            let b = DMatrix::from_fn(n, n, |i, j| awkward(i * n + j + 3));
            let mut spd = &b * b.transpose() + DMatrix::identity(n, n);
            for (i, j) in (0..n).flat_map(|i| (0..n).map(move |j| (i, j))) {
                if (i < n / 2) != (j < n / 2) {
                    spd[(i, j)] = 0.0;
                }
            }
            let factor = factor_of(&spd);
            let expected = axpy_form(spd.as_slice(), n);
            let lower = |l: &[f64]| (0..n).flat_map(|j| (j..n).map(move |i| l[j * n + i])).collect::<Vec<_>>();
            assert_eq!(bits(&lower(&factor.lower)), bits(&lower(&expected)), "n = {n}");
        }
    }

    #[test]
    fn interleaved_columns_are_single_solves_bit_for_bit() {
        let n = 20;
        let b = DMatrix::from_fn(n, n, |i, j| awkward(i * n + j + 5));
        let factor = factor_of(&(&b * b.transpose() + DMatrix::identity(n, n)));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Columns of a buffer, one a unit vector with leading zeros, the others dense.
        let firsts = [0, 7, 0, n - 1, 3];
        let mut buffer: Vec<f64> = (0..firsts.len() * n).map(|i| awkward(2 * i + 1)).collect();
        for (c, &first) in firsts.iter().enumerate() {
            buffer[c * n..c * n + first].fill(0.0);
        }
        let mut expected = buffer.clone();
        for (c, &first) in firsts.iter().enumerate() {
            factor.forward_substitute_from(&mut expected[c * n..(c + 1) * n], first);
        }
        let columns: Vec<(usize, usize)> = firsts.iter().copied().enumerate().collect();
        factor.forward_substitute_columns(&mut buffer, &columns);
        assert_eq!(bits(&buffer), bits(&expected));
    }

    #[test]
    fn four_dots_at_a_time_are_dot_bit_for_bit() {
        let (len, count) = (19, 11);
        let vectors: Vec<Vec<f64>> = (0..count).map(|j| (0..len).map(|c| awkward(j * 31 + c)).collect()).collect();
        let x: Vec<f64> = (0..len).map(|c| awkward(1000 + c)).collect();
        let mut out = vec![f64::NAN; count];
        dots(|j| &vectors[j], |_| len, &x, &mut out);
        for (j, value) in out.iter().enumerate() {
            assert_eq!(value.to_bits(), dot(&vectors[j], &x, len).to_bits(), "vector {j}");
        }
    }

    #[test]
    fn cholesky_rejects_an_indefinite_matrix() {
        let mut factor = CholeskyFactor::new(2);
        factor.matrix_mut().copy_from_slice(&[1.0, 2.0, 2.0, 1.0]);
        assert!(!factor.factorise());
    }
}
