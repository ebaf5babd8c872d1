//! Active-set solves of the condensed problem: for a guessed active set, the equality-constrained QP is
//! solved exactly (range-space method on the Cholesky factor of the Hessian), then the KKT conditions are
//! checked; a failed check changes the guess, one element at a time ([`exchange`]), and the solve
//! repeats. A guess is only ever accepted after the check, which makes the warm start safe.

mod exchange;

use super::CondensedData;
use crate::qp::dense::{
    add_rank_one_lower, backward_substitute, cholesky_in_place, cholesky_solve, dot, forward_substitute,
};
use exchange::Check;

/// An equality whose Schur-complement pivot falls below this fraction of its own norm is linearly
/// dependent on the ones before it (e.g. the step-1 `y` and `psi` rows and the first steering bound all
/// depend on `delta_0` only) and is dropped from the solve; its residual is checked instead.
const DEPENDENT_PIVOT: f64 = 1e-10;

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

/// One equality of the equality-constrained subproblem: an input at a bound or a row at a bound.
#[derive(Debug, Clone, Copy)]
enum Equality {
    Input { index: usize, value: f64 },
    Row { index: usize, value: f64 },
}

impl Equality {
    /// Where its projected column is kept: inputs first (`0..n`), then rows (`n..n + m`).
    fn slot(&self, n: usize) -> usize {
        match *self {
            Equality::Input { index, .. } => index,
            Equality::Row { index, .. } => n + index,
        }
    }
}

/// Workspace of the active-set solves, sized once.
#[derive(Clone)]
pub(super) struct ActiveSetSolver {
    n: usize,
    factor: Vec<f64>,
    gradient: Vec<f64>,
    unconstrained: Vec<f64>,
    equalities: Vec<Equality>,
    /// Columns `L^{-1} c_e` by [`Equality::slot`] (`n` entries each), valid where `projected_stamp`
    /// equals `factor_generation`: a column depends on the factor and its constraint only, so the rounds
    /// that reuse the factor project only the equalities they add.
    projected: Vec<f64>,
    projected_stamp: Vec<u64>,
    factor_generation: u64,
    /// Equalities kept in the solve (linearly independent), and the Cholesky factor of their Schur
    /// complement `S = Y'Y` (leading dimension `n`).
    independent: Vec<usize>,
    dependent: Vec<bool>,
    schur: Vec<f64>,
    /// Multipliers of the kept equalities, then scattered to `multipliers` (0 for dropped ones).
    reduced_multipliers: Vec<f64>,
    multipliers: Vec<f64>,
    correction: Vec<f64>,
    solution: Vec<f64>,
    /// Scratch of the KKT check (`n` entries each).
    residual: Vec<f64>,
    scratch: Vec<f64>,
    /// The guesses of this round and the one before, to detect a two-round cycle.
    current_guess: ActiveSet,
    previous_guess: ActiveSet,
    /// The rows beyond a bound that `factor`, `gradient` and `unconstrained` were built with, valid while
    /// `factor_valid` (within one [`iterate`](Self::iterate) call, whose data is fixed). Those three depend
    /// on the data and on that set only, so a round whose exchange moved an equality (the common case)
    /// reuses them instead of factoring again. `beyond` is this round's set.
    factored_rows: Vec<(usize, RowState)>,
    factor_valid: bool,
    beyond: Vec<(usize, RowState)>,
}

impl ActiveSetSolver {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            factor: vec![0.0; n * n],
            gradient: vec![0.0; n],
            unconstrained: vec![0.0; n],
            equalities: Vec::with_capacity(n + m),
            projected: vec![0.0; n * (n + m)],
            projected_stamp: vec![0; n + m],
            factor_generation: 0,
            independent: Vec::with_capacity(n),
            dependent: Vec::with_capacity(n + m),
            schur: vec![0.0; n * n],
            reduced_multipliers: vec![0.0; n],
            multipliers: vec![0.0; n + m],
            correction: vec![0.0; n],
            solution: vec![0.0; n],
            residual: vec![0.0; n],
            scratch: vec![0.0; n],
            current_guess: ActiveSet::new(n, m),
            previous_guess: ActiveSet::new(n, m),
            factored_rows: Vec::with_capacity(m),
            factor_valid: false,
            beyond: Vec::with_capacity(m),
        }
    }

    /// The inputs of the last verified solve.
    pub fn solution(&self) -> &[f64] {
        &self.solution
    }

    /// Up to `limit` solve-check-exchange rounds from `guess`. Returns whether a solve verified (then
    /// [`solution`](Self::solution) is the exact optimum and `guess` its active set) and the solves done.
    /// Stops early when an exchange returns to the guess of the round before (the exchanges would cycle).
    pub fn iterate(&mut self, data: &CondensedData, guess: &mut ActiveSet, limit: u32, tolerance: f64) -> (bool, u32) {
        // New data: nothing factored for it yet.
        self.factor_valid = false;
        for solves in 1..=limit {
            if !self.solve_equality_constrained(data, guess) {
                return (false, solves);
            }
            self.current_guess.clone_from(guess);
            match self.check_and_exchange(data, guess, tolerance) {
                Check::Optimal => return (true, solves),
                Check::Unreliable => return (false, solves),
                Check::Exchanged => {}
            }
            if solves > 1 && *guess == self.previous_guess {
                return (false, solves);
            }
            std::mem::swap(&mut self.previous_guess, &mut self.current_guess);
        }
        (false, limit)
    }

    /// Solves `min 1/2 u'Mu + f~'u s.t. C u = d`, where `M`, `f~` include the penalties of the rows beyond
    /// their bounds and `C u = d` the inputs and rows at a bound. `false` if the system is singular.
    fn solve_equality_constrained(&mut self, data: &CondensedData, guess: &ActiveSet) -> bool {
        let n = self.n;
        self.beyond.clear();
        self.beyond.extend(
            guess
                .rows
                .iter()
                .enumerate()
                .filter(|(_, s)| matches!(s, RowState::AboveUpper | RowState::BelowLower))
                .map(|(r, &s)| (r, s)),
        );
        let reuse = self.factor_valid && self.factored_rows == self.beyond;
        if !reuse {
            self.factor_valid = false;
            self.factor.copy_from_slice(&data.hessian);
            self.gradient.copy_from_slice(&data.gradient);
        }
        self.equalities.clear();
        for (i, state) in guess.inputs.iter().enumerate() {
            match state {
                BoundState::Free => {}
                BoundState::AtUpper => self.equalities.push(Equality::Input { index: i, value: data.upper[i] }),
                BoundState::AtLower => self.equalities.push(Equality::Input { index: i, value: data.lower[i] }),
            }
        }
        for (r, state) in guess.rows.iter().enumerate() {
            let (g, len, c) = (data.row(r), data.row_len[r], data.row_offset[r]);
            let (l, q) = (data.penalty_linear[r], data.penalty_quadratic[r]);
            let linear = match state {
                RowState::Free => continue,
                RowState::AtUpper => {
                    self.equalities.push(Equality::Row { index: r, value: data.row_upper[r] - c });
                    continue;
                }
                RowState::AtLower => {
                    self.equalities.push(Equality::Row { index: r, value: data.row_lower[r] - c });
                    continue;
                }
                RowState::AboveUpper => l + 2.0 * q * (c - data.row_upper[r]),
                RowState::BelowLower => 2.0 * q * (c - data.row_lower[r]) - l,
            };
            if reuse {
                continue;
            }
            if !linear.is_finite() {
                return false;
            }
            add_rank_one_lower(&mut self.factor, n, 2.0 * q, g, len);
            for col in 0..len {
                self.gradient[col] += linear * g[col];
            }
        }
        let m = self.equalities.len();
        if !reuse {
            if !cholesky_in_place(&mut self.factor, n) {
                return false;
            }
            for (u, f) in self.unconstrained.iter_mut().zip(&self.gradient) {
                *u = -f;
            }
            cholesky_solve(&self.factor, n, &mut self.unconstrained);
            // The factor now belongs to this round's rows beyond a bound.
            std::mem::swap(&mut self.factored_rows, &mut self.beyond);
            self.factor_valid = true;
            self.factor_generation += 1;
        }
        // Range space: S = C M^-1 C' = Y'Y with Y = L^-1 C'; S y = C u_bar - d; u = u_bar - M^-1 C'y.
        // S is factored one equality at a time, dropping those that depend on the ones already kept.
        self.independent.clear();
        self.dependent.clear();
        for (e, eq) in self.equalities.iter().enumerate() {
            let slot = eq.slot(n);
            if self.projected_stamp[slot] != self.factor_generation {
                let column = &mut self.projected[slot * n..(slot + 1) * n];
                column.fill(0.0);
                match *eq {
                    Equality::Input { index, .. } => column[index] = 1.0,
                    Equality::Row { index, .. } => {
                        column[..data.row_len[index]].copy_from_slice(&data.row(index)[..data.row_len[index]])
                    }
                }
                forward_substitute(&self.factor, n, n, column);
                self.projected_stamp[slot] = self.factor_generation;
            }
            let kept = self.independent.len();
            let norm = dot(&self.projected[slot * n..], &self.projected[slot * n..], n);
            if kept == n {
                self.dependent.push(true);
                continue;
            }
            // Next row of the factor of S: l = L_S^-1 s_e, pivot = Y_e'Y_e - l'l (stored as column
            // `kept` of the transposed factor, i.e. entries (j, kept) at schur[j * n + kept]).
            for (j, &i) in self.independent.iter().enumerate() {
                let other = self.equalities[i].slot(n);
                self.schur[j * n + kept] = dot(&self.projected[other * n..], &self.projected[slot * n..], n);
            }
            let mut pivot = norm;
            for j in 0..kept {
                let mut value = self.schur[j * n + kept];
                for k in 0..j {
                    value -= self.schur[k * n + j] * self.schur[k * n + kept];
                }
                value /= self.schur[j * n + j];
                self.schur[j * n + kept] = value;
                pivot -= value * value;
            }
            if !(pivot > DEPENDENT_PIVOT * norm) {
                self.dependent.push(true);
                continue;
            }
            self.schur[kept * n + kept] = pivot.sqrt();
            self.independent.push(e);
            self.dependent.push(false);
        }
        let kept = self.independent.len();
        for (slot, &e) in self.independent.iter().enumerate() {
            self.reduced_multipliers[slot] = match self.equalities[e] {
                Equality::Input { index, value } => self.unconstrained[index] - value,
                Equality::Row { index, value } => {
                    dot(data.row(index), &self.unconstrained, data.row_len[index]) - value
                }
            };
        }
        // schur[j * n + i] (j < i) holds L_S[i, j]: the same layout as the factors of cholesky_in_place.
        forward_substitute(&self.schur, n, kept, &mut self.reduced_multipliers);
        backward_substitute(&self.schur, n, kept, &mut self.reduced_multipliers);
        self.multipliers[..m].fill(0.0);
        for (slot, &e) in self.independent.iter().enumerate() {
            self.multipliers[e] = self.reduced_multipliers[slot];
        }
        self.correction.fill(0.0);
        for (e, eq) in self.equalities.iter().enumerate() {
            let y = self.multipliers[e];
            match *eq {
                Equality::Input { index, .. } => self.correction[index] += y,
                Equality::Row { index, .. } => {
                    for (c, g) in self.correction.iter_mut().zip(&data.row(index)[..data.row_len[index]]) {
                        *c += y * g;
                    }
                }
            }
        }
        cholesky_solve(&self.factor, n, &mut self.correction);
        for ((u, bar), c) in self.solution.iter_mut().zip(&self.unconstrained).zip(&self.correction) {
            *u = bar - c;
        }
        self.solution.iter().all(|u| u.is_finite())
    }
}
