//! The active set of a condensed solution: where each input and soft row sits relative to its bounds.
//! It is what a solve leaves for the next one (shifted by a step), what the interior point hands to the
//! dual method, and what an environment snapshot stores of a controller's warm start.

/// Where a soft row `g'u + c` sits relative to its bounds `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum RowState {
    /// Strictly inside: no slack, no multiplier.
    Free,
    /// On the bound, slack zero; multiplier in `[0, l]` (the slack's linear penalty).
    AtUpper,
    AtLower,
    /// Beyond the bound: the slack is positive and its penalty is part of the objective.
    AboveUpper,
    BelowLower,
}

/// Where an input sits relative to its hard bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum BoundState {
    Free,
    AtUpper,
    AtLower,
}

/// A guess of the optimal active set: one state per soft row and per input.
#[derive(Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) struct ActiveSet {
    pub rows: Vec<RowState>,
    pub inputs: Vec<BoundState>,
}

impl Clone for ActiveSet {
    fn clone(&self) -> Self {
        Self { rows: self.rows.clone(), inputs: self.inputs.clone() }
    }

    /// Into the existing buffers (the derived `clone_from` would allocate new ones): the solves copy
    /// guesses on every round.
    fn clone_from(&mut self, source: &Self) {
        self.rows.clone_from(&source.rows);
        self.inputs.clone_from(&source.inputs);
    }
}

impl ActiveSet {
    pub fn new(n: usize, m: usize) -> Self {
        Self { rows: vec![RowState::Free; m], inputs: vec![BoundState::Free; n] }
    }

    pub fn clear(&mut self) {
        self.rows.fill(RowState::Free);
        self.inputs.fill(BoundState::Free);
    }

    /// `last` moved one control step on: its step `k + 1` becomes step `k`, the last step is repeated.
    /// Rows are laid out as in [`CondensedData`]: `3` state rows per step, then one safety row per step.
    pub fn shift_from(&mut self, last: &Self, horizon: usize) {
        shift(&mut self.inputs, &last.inputs, 2);
        let state_rows = 3 * horizon;
        shift(&mut self.rows[..state_rows], &last.rows[..state_rows], 3);
        if self.rows.len() > state_rows {
            shift(&mut self.rows[state_rows..], &last.rows[state_rows..], 1);
        }
    }
}

/// `out` = `from` advanced by one step of `per_step` entries, the last step repeated.
fn shift<T: Copy>(out: &mut [T], from: &[T], per_step: usize) {
    let len = from.len();
    out[..len - per_step].copy_from_slice(&from[per_step..]);
    out[len - per_step..].copy_from_slice(&from[len - per_step..]);
}
