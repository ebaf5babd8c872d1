//! In-place dense kernels for the condensed backend's small symmetric systems (`n = 2N` unknowns):
//! Cholesky factorisation and triangular solves on column-major buffers allocated once, so a solve
//! allocates nothing (nalgebra's decompositions take their matrix by value).

/// Overwrites the lower triangle of the `n x n` column-major matrix `a` (leading dimension `n`) with its
/// Cholesky factor `L` (`a = L L'`). Returns `false` if `a` is not numerically positive definite.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    // Left-looking, column by column: column j -= L[j, k] * column k for k < j (contiguous axpys, which
    // vectorise), then scale by the pivot.
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j * n);
        let column = &mut rest[..n];
        for k in 0..j {
            let previous = &done[k * n..(k + 1) * n];
            let factor = previous[j];
            if factor != 0.0 {
                for (c, p) in column[j..].iter_mut().zip(&previous[j..]) {
                    *c -= factor * p;
                }
            }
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

/// Solves `L y = b` in place for the leading `n x n` block of `l` (leading dimension `ld`).
pub(crate) fn forward_substitute(l: &[f64], ld: usize, n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[k * ld + i] * b[k];
        }
        b[i] = s / l[i * ld + i];
    }
}

/// Solves `L' x = y` in place (same layout as [`forward_substitute`]).
pub(crate) fn backward_substitute(l: &[f64], ld: usize, n: usize, y: &mut [f64]) {
    for i in (0..n).rev() {
        let mut s = y[i];
        let column = &l[i * ld..i * ld + n];
        for k in i + 1..n {
            s -= column[k] * y[k];
        }
        y[i] = s / l[i * ld + i];
    }
}

/// Solves `L L' x = b` in place (`L` from [`cholesky_in_place`], leading dimension `n`).
pub(crate) fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    forward_substitute(l, n, n, b);
    backward_substitute(l, n, n, b);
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn cholesky_solve_matches_nalgebra_on_a_random_spd_matrix() {
        let n = 7;
        let b = DMatrix::from_fn(n, n, |i, j| ((i * 31 + j * 17) % 11) as f64 / 5.0 - 1.0);
        let spd = &b * b.transpose() + DMatrix::identity(n, n);
        let rhs: Vec<f64> = (0..n).map(|i| i as f64 - 2.5).collect();
        let mut a = spd.as_slice().to_vec();
        assert!(cholesky_in_place(&mut a, n));
        let mut x = rhs.clone();
        cholesky_solve(&a, n, &mut x);
        let expected = spd.cholesky().unwrap().solve(&nalgebra::DVector::from_vec(rhs));
        for i in 0..n {
            assert!((x[i] - expected[i]).abs() < 1e-12, "{} vs {}", x[i], expected[i]);
        }
    }

    #[test]
    fn cholesky_rejects_an_indefinite_matrix() {
        let mut a = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_in_place(&mut a, 2));
    }
}
