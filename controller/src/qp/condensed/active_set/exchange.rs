//! The KKT check after an equality-constrained solve, and the exchange rule that turns a failed check
//! into the next guess: one element per solve, the worst multiplier first.
//!
//! The textbook primal-dual update (Hintermueller, Ito and Kunisch 2002) moves every violated element at
//! once. It fails on this problem because the safety rows of consecutive steps are nearly dependent:
//! forced onto their bounds together, their multipliers alternate in sign and grow (5e3, -1e3, 6e2, ...),
//! so releasing every wrong-signed one overshoots and the guesses wander (measured: 3.4 % of closed-loop
//! EV calls then needed the interior point). Changing one element per solve, as the classical active-set
//! methods do (Nocedal and Wright, "Numerical Optimization", 2nd ed. 2006, section 16.5: release the most
//! negative multiplier; Goldfarb and Idnani 1983: add the most violated constraint), leaves 0.4 %. There
//! is no step-length test, so the iteration is not monotone; its result counts only once the check passes.

use super::{ActiveSet, ActiveSetSolver, BoundState, Equality, RowState};
use crate::qp::condensed::CondensedData;
use crate::qp::dense::dot;

/// The outcome of [`ActiveSetSolver::check_and_exchange`].
pub(in crate::qp::condensed) enum Check {
    /// Every KKT condition holds: the last solution is the optimum.
    Optimal,
    /// One element of the guess (or the dropped dependent equalities that fail) changed.
    Exchanged,
}

/// A change of one element of the guess.
#[derive(Debug, Clone, Copy)]
enum Change {
    Input { index: usize, state: BoundState },
    Row { index: usize, state: RowState },
}

impl Change {
    fn apply(self, guess: &mut ActiveSet) {
        match self {
            Change::Input { index, state } => guess.inputs[index] = state,
            Change::Row { index, state } => guess.rows[index] = state,
        }
    }
}

/// The largest violation seen so far and the change it asks for.
#[derive(Default)]
struct Worst(Option<(f64, Change)>);

impl Worst {
    fn offer(&mut self, violation: f64, change: Change) {
        if self.0.map_or(true, |(worst, _)| violation > worst) {
            self.0 = Some((violation, change));
        }
    }
}

impl ActiveSetSolver {
    /// Checks the KKT conditions of the last solve against `guess`. If one fails, changes one element of
    /// `guess`: the equality whose multiplier has the wrong sign (or, for a soft row, exceeds its slack's
    /// linear penalty `l`) by the most is released; failing that, the element that violates its bound by
    /// the most is moved onto it; failing that, dropped dependent equalities that do not hold are freed.
    /// Violations are compared per unit of constraint normal (a row's multiplier times `|g|`, its
    /// violation divided by `|g|`), so inputs and rows of any scale compete fairly.
    pub(in crate::qp::condensed) fn check_and_exchange(&mut self, data: &CondensedData, guess: &mut ActiveSet, tolerance: f64) -> Check {
        let worst_multiplier = self.worst_multiplier(data, guess, tolerance);
        if let Some((_, change)) = worst_multiplier.0 {
            change.apply(guess);
            return Check::Exchanged;
        }
        let worst_bound = self.worst_bound(data, guess, tolerance);
        if let Some((_, change)) = worst_bound.0 {
            change.apply(guess);
            return Check::Exchanged;
        }
        if self.free_failed_dependent_equalities(data, guess, tolerance) {
            return Check::Exchanged;
        }
        Check::Optimal
    }

    /// Multipliers of the kept equalities (Lagrangian `M u + f~ + C'y`): `y >= 0` at an upper bound,
    /// `<= 0` at a lower one, and a soft row's `|y| <= l` (beyond it the slack pays off).
    fn worst_multiplier(&self, data: &CondensedData, guess: &ActiveSet, tolerance: f64) -> Worst {
        let mut worst = Worst::default();
        for (e, eq) in self.equalities.iter().enumerate() {
            if self.dependent[e] {
                continue;
            }
            let y = self.multipliers[e];
            match *eq {
                Equality::Input { index, .. } => {
                    let sign = if guess.inputs[index] == BoundState::AtUpper { 1.0 } else { -1.0 };
                    if sign * y < -tolerance {
                        worst.offer(-sign * y, Change::Input { index, state: BoundState::Free });
                    }
                }
                Equality::Row { index, .. } => {
                    let upper = guess.rows[index] == RowState::AtUpper;
                    let multiplier = if upper { y } else { -y };
                    let cap = data.penalty_linear[index];
                    let slack_tol = tolerance * (1.0 + cap);
                    let norm = || dot(data.row(index), data.row(index), data.row_len[index]).sqrt();
                    if multiplier < -slack_tol {
                        worst.offer(-multiplier * norm(), Change::Row { index, state: RowState::Free });
                    } else if multiplier > cap + slack_tol {
                        let beyond = if upper { RowState::AboveUpper } else { RowState::BelowLower };
                        worst.offer((multiplier - cap) * norm(), Change::Row { index, state: beyond });
                    }
                }
            }
        }
        worst
    }

    /// Free inputs outside their box, free rows outside their bounds, and rows beyond a bound whose value
    /// came back inside it (their penalty piece no longer applies).
    fn worst_bound(&self, data: &CondensedData, guess: &ActiveSet, tolerance: f64) -> Worst {
        let primal_tol = |bound: f64| tolerance * (1.0 + bound.abs());
        let mut worst = Worst::default();
        for (i, state) in guess.inputs.iter().enumerate() {
            let (u, lo, hi) = (self.solution[i], data.lower[i], data.upper[i]);
            if *state != BoundState::Free {
                continue;
            }
            if u > hi + primal_tol(hi) {
                worst.offer(u - hi, Change::Input { index: i, state: BoundState::AtUpper });
            } else if u < lo - primal_tol(lo) {
                worst.offer(lo - u, Change::Input { index: i, state: BoundState::AtLower });
            }
        }
        for (r, state) in guess.rows.iter().enumerate() {
            if matches!(state, RowState::AtUpper | RowState::AtLower) {
                continue;
            }
            let (g, len) = (data.row(r), data.row_len[r]);
            let value = dot(g, &self.solution, len) + data.row_offset[r];
            let (lo, hi) = (data.row_lower[r], data.row_upper[r]);
            let (violation, state) = match state {
                RowState::Free if value > hi + primal_tol(hi) => (value - hi, RowState::AtUpper),
                RowState::Free if value < lo - primal_tol(lo) => (lo - value, RowState::AtLower),
                RowState::AboveUpper if value < hi - primal_tol(hi) => (hi - value, RowState::AtUpper),
                RowState::BelowLower if value > lo + primal_tol(lo) => (value - lo, RowState::AtLower),
                _ => continue,
            };
            let norm = dot(g, g, len).sqrt();
            if norm > 0.0 {
                worst.offer(violation / norm, Change::Row { index: r, state });
            }
        }
        worst
    }

    /// An equality dropped from the solve as dependent must hold by itself; where it does not, the guess is
    /// inconsistent there and the element is freed. Returns whether one was.
    fn free_failed_dependent_equalities(&self, data: &CondensedData, guess: &mut ActiveSet, tolerance: f64) -> bool {
        let mut freed = false;
        for (e, eq) in self.equalities.iter().enumerate() {
            if !self.dependent[e] {
                continue;
            }
            let (residual, bound, change) = match *eq {
                Equality::Input { index, value } => (self.solution[index] - value, value, Change::Input { index, state: BoundState::Free }),
                Equality::Row { index, value } => {
                    let residual = dot(data.row(index), &self.solution, data.row_len[index]) - value;
                    (residual, value, Change::Row { index, state: RowState::Free })
                }
            };
            if residual.abs() > tolerance * (1.0 + bound.abs()) {
                change.apply(guess);
                freed = true;
            }
        }
        freed
    }
}
