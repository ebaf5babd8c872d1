//! A CSC matrix whose sparsity pattern is fixed at construction, so clarabel's in-place data updates can
//! be used between MPC calls. Entries are addressed by the slot returned when they were declared.

use clarabel::algebra::CscMatrix;

/// Collects the structurally nonzero entries of a matrix before it is compressed.
pub(crate) struct PatternBuilder {
    rows: usize,
    cols: usize,
    entries: Vec<(usize, usize)>,
}

impl PatternBuilder {
    pub fn new(rows: usize, cols: usize) -> Self {
        Self { rows, cols, entries: Vec::new() }
    }

    /// Declares entry `(row, col)` and returns its slot. Each entry may be declared once.
    pub fn add(&mut self, row: usize, col: usize) -> usize {
        debug_assert!(row < self.rows && col < self.cols, "entry ({row}, {col}) out of range");
        self.entries.push((row, col));
        self.entries.len() - 1
    }

    pub fn finish(self) -> FixedPatternMatrix {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&i| (self.entries[i].1, self.entries[i].0));
        debug_assert!(
            order.windows(2).all(|w| self.entries[w[0]] != self.entries[w[1]]),
            "an entry was declared twice"
        );
        let mut colptr = vec![0usize; self.cols + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut slot_to_nz = vec![0usize; order.len()];
        for (nz, &slot) in order.iter().enumerate() {
            let (r, c) = self.entries[slot];
            colptr[c + 1] += 1;
            rowval.push(r);
            slot_to_nz[slot] = nz;
        }
        for c in 0..self.cols {
            colptr[c + 1] += colptr[c];
        }
        let nzval = vec![0.0; order.len()];
        FixedPatternMatrix { csc: CscMatrix::new(self.rows, self.cols, colptr, rowval, nzval), slot_to_nz }
    }
}

/// CSC matrix plus the map from declaration slots to positions in `nzval`.
pub(crate) struct FixedPatternMatrix {
    pub csc: CscMatrix<f64>,
    slot_to_nz: Vec<usize>,
}

impl FixedPatternMatrix {
    pub fn set(&mut self, slot: usize, value: f64) {
        self.csc.nzval[self.slot_to_nz[slot]] = value;
    }

    pub fn add_to(&mut self, slot: usize, value: f64) {
        self.csc.nzval[self.slot_to_nz[slot]] += value;
    }
}
