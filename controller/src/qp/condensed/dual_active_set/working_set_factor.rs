//! The `L D L'` factor of the working set's dual Hessian `K`, kept up to date as constraints join (a row
//! and column appended: one forward substitution) and leave (a row and column deleted, the rows after
//! it restored by a rank-one update: method C1 of Gill, Golub, Murray and Saunders, "Methods for
//! modifying matrix factorizations", Math. Comp. 28, 1974), so an iteration of the dual method costs
//! `O(k^2)` for `k` members instead of a new `O(k^3)` factorisation. This is how DAQP maintains its
//! factor (Arnstrom, Bemporad and Axehill 2022, section IV).

/// `K = L D L'` of at most `capacity` members; all buffers are sized at construction.
#[derive(Debug, Clone)]
pub(super) struct WorkingSetFactor {
    capacity: usize,
    size: usize,
    /// Unit lower-triangular `L`, row-major with `capacity` entries a row (only `j < i` is read).
    lower: Vec<f64>,
    diagonal: Vec<f64>,
    scratch: Vec<f64>,
}

impl WorkingSetFactor {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            size: 0,
            lower: vec![0.0; capacity * capacity],
            diagonal: vec![0.0; capacity],
            scratch: vec![0.0; capacity],
        }
    }

    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.size
    }

    pub fn clear(&mut self) {
        self.size = 0;
    }

    /// Appends a member whose entries of `K` against the current members are `column` and whose own
    /// entry is `diagonal`. Refuses (and changes nothing) when the new pivot is not above
    /// `relative_pivot * diagonal`: the member is then linearly dependent on the current ones in `K`.
    pub fn append(&mut self, column: &[f64], diagonal: f64, relative_pivot: f64) -> bool {
        let (k, cap) = (self.size, self.capacity);
        if k == cap {
            return false;
        }
        // z = L^-1 column, new row z' D^-1, pivot diagonal - z' D^-1 z.
        let mut pivot = diagonal;
        for i in 0..k {
            let row = &self.lower[i * cap..i * cap + i];
            let z = column[i] - row.iter().zip(&self.scratch[..i]).map(|(l, z)| l * z).sum::<f64>();
            self.scratch[i] = z;
            pivot -= z * z / self.diagonal[i];
        }
        if !(pivot > relative_pivot * diagonal) || !pivot.is_finite() {
            return false;
        }
        for i in 0..k {
            self.lower[k * cap + i] = self.scratch[i] / self.diagonal[i];
        }
        self.diagonal[k] = pivot;
        self.size += 1;
        true
    }

    /// Deletes member `p`: the factor of `K` without its row and column.
    pub fn remove(&mut self, p: usize) {
        let (k, cap) = (self.size, self.capacity);
        // The trailing block's factor absorbs d_p w w' with w = L[p+1.., p] (method C1; a positive
        // weight, so every new pivot grows and the update is stable).
        for i in p + 1..k {
            self.scratch[i] = self.lower[i * cap + p];
        }
        let mut alpha = self.diagonal[p];
        for j in p + 1..k {
            let w = self.scratch[j];
            let d = self.diagonal[j];
            let updated = d + alpha * w * w;
            let beta = w * alpha / updated;
            alpha *= d / updated;
            self.diagonal[j] = updated;
            for r in j + 1..k {
                self.scratch[r] -= w * self.lower[r * cap + j];
                self.lower[r * cap + j] += beta * self.scratch[r];
            }
        }
        // Rows after p move up one, their entries right of column p left one.
        for i in p + 1..k {
            let (before, row) = self.lower.split_at_mut(i * cap);
            let target = &mut before[(i - 1) * cap..];
            target[..p].copy_from_slice(&row[..p]);
            target[p..i - 1].copy_from_slice(&row[p + 1..i]);
            self.diagonal[i - 1] = self.diagonal[i];
        }
        self.size -= 1;
    }

    /// Solves `K x = b` in place (`b` has the current members' length).
    pub fn solve(&self, b: &mut [f64]) {
        let (k, cap) = (self.size, self.capacity);
        for i in 0..k {
            let row = &self.lower[i * cap..i * cap + i];
            b[i] -= row.iter().zip(&b[..i]).map(|(l, x)| l * x).sum::<f64>();
        }
        for (x, d) in b[..k].iter_mut().zip(&self.diagonal) {
            *x /= d;
        }
        for i in (0..k).rev() {
            let x = b[i];
            if x != 0.0 {
                for j in 0..i {
                    b[j] -= self.lower[i * cap + j] * x;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// A positive definite `size x size` matrix with entries of mixed signs.
    fn spd(size: usize) -> DMatrix<f64> {
        let b = DMatrix::from_fn(size, size + 2, |i, j| ((i * 37 + j * 11) % 13) as f64 / 6.0 - 1.0);
        &b * b.transpose() + DMatrix::identity(size, size) * 0.1
    }

    /// The factor of `k` restricted to `members` (in that order) solves like nalgebra's LU of that block.
    fn assert_solves(factor: &WorkingSetFactor, k: &DMatrix<f64>, members: &[usize]) {
        let size = members.len();
        assert_eq!(factor.len(), size);
        let block = DMatrix::from_fn(size, size, |i, j| k[(members[i], members[j])]);
        let rhs: Vec<f64> = (0..size).map(|i| i as f64 * 0.7 - 1.3).collect();
        let expected = block.lu().solve(&DVector::from_vec(rhs.clone())).expect("non-singular block");
        let mut x = rhs;
        factor.solve(&mut x);
        for i in 0..size {
            assert!((x[i] - expected[i]).abs() < 1e-9 * (1.0 + expected[i].abs()), "{} vs {}", x[i], expected[i]);
        }
    }

    fn append(factor: &mut WorkingSetFactor, k: &DMatrix<f64>, members: &mut Vec<usize>, joining: usize) -> bool {
        let column: Vec<f64> = members.iter().map(|&m| k[(m, joining)]).collect();
        let joined = factor.append(&column, k[(joining, joining)], 1e-10);
        if joined {
            members.push(joining);
        }
        joined
    }

    #[test]
    fn appends_and_removals_in_any_order_solve_like_a_fresh_factorisation() {
        let k = spd(8);
        let mut factor = WorkingSetFactor::new(8);
        let mut members = Vec::new();
        for joining in [3, 0, 7, 5, 1] {
            assert!(append(&mut factor, &k, &mut members, joining));
            assert_solves(&factor, &k, &members);
        }
        for position in [1, 3, 0] {
            factor.remove(position);
            members.remove(position);
            assert_solves(&factor, &k, &members);
        }
        for joining in [2, 6, 4, 3] {
            assert!(append(&mut factor, &k, &mut members, joining));
            assert_solves(&factor, &k, &members);
        }
        let last = members.len() - 1;
        factor.remove(last);
        members.remove(last);
        assert_solves(&factor, &k, &members);
    }

    #[test]
    fn a_dependent_member_is_refused_and_the_factor_unchanged() {
        // Three normals in the plane: the third is the sum of the first two, so its Gram matrix is singular.
        let normals = DMatrix::from_row_slice(3, 2, &[1.0, 0.5, -0.3, 2.0, 0.7, 2.5]);
        let k = &normals * normals.transpose();
        let mut factor = WorkingSetFactor::new(3);
        let mut members = Vec::new();
        assert!(append(&mut factor, &k, &mut members, 0));
        assert!(append(&mut factor, &k, &mut members, 1));
        assert!(!append(&mut factor, &k, &mut members, 2));
        assert_solves(&factor, &k, &members);
    }
}
