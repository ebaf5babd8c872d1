//! The KKT check after an equality-constrained solve, and the exchange rule that turns a failed check
//! into the next guess: one element per solve, the worst multiplier first.
//!
//! The textbook primal-dual update (Hintermueller, Ito and Kunisch 2002) moves every violated element at
//! once. It fails on this problem because the safety rows of consecutive steps are nearly dependent:
//! forced onto their bounds together, their multipliers alternate in sign and grow (5e3, -1e3, 6e2, ...),
//! so releasing every wrong-signed one overshoots and the guesses wander; one change per solve settles
//! (the comparison is in the CHANGELOG and docs/architecture.md).
//!
//! The rule is inspired by the classical active-set methods - release the most negative multiplier (the
//! primal method of Nocedal and Wright, "Numerical Optimization", 2nd ed. 2006, section 16.5), add the
//! most violated constraint (the dual method of Goldfarb and Idnani 1983) - but takes full steps: without
//! their step-length tests the iteration is neither monotone nor guaranteed to terminate, so its result
//! counts only once the check passes, and a guess that comes back after two exchanges ends it
//! ([`ActiveSetSolver::iterate`]).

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

/// Feasibility tolerance at a bound, relative to the bound's size.
fn primal_tolerance(tolerance: f64, bound: f64) -> f64 {
    tolerance * (1.0 + bound.abs())
}

/// The largest violation seen so far and the change it asks for.
#[derive(Default)]
struct Worst(Option<(f64, Change)>);

impl Worst {
    fn offer(&mut self, violation: f64, change: Change) {
        if self.0.is_none_or(|(worst, _)| violation > worst) {
            self.0 = Some((violation, change));
        }
    }
}

impl ActiveSetSolver {
    /// Checks the KKT conditions of the last solve against `guess`. If one fails, changes `guess`: the
    /// equality whose multiplier has the wrong sign by the most is released (a soft row whose multiplier
    /// exceeds its slack's linear penalty `l` moves beyond its bound instead); failing that, the element
    /// that violates its bound by the most is moved onto it; failing that, every dropped dependent
    /// equality that does not hold is moved to the piece its value lies in. Violations are compared per
    /// unit of constraint normal (a row's multiplier times `|g|`, its violation divided by `|g|`), so
    /// inputs and rows of any scale compete fairly.
    pub(in crate::qp::condensed) fn check_and_exchange(
        &mut self,
        data: &CondensedData,
        guess: &mut ActiveSet,
        tolerance: f64,
    ) -> Check {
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
        if self.move_failed_dependent_equalities(data, guess, tolerance) {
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
    /// came back inside it (their penalty piece no longer applies). A row with `g = 0` (no input moves
    /// it, e.g. a step-1 safety row whose normal is perpendicular to the heading) is exempt: its penalty
    /// is a constant, whatever its state.
    fn worst_bound(&self, data: &CondensedData, guess: &ActiveSet, tolerance: f64) -> Worst {
        let mut worst = Worst::default();
        for (i, state) in guess.inputs.iter().enumerate() {
            if *state != BoundState::Free {
                continue;
            }
            let (u, lo, hi) = (self.solution[i], data.lower[i], data.upper[i]);
            if u > hi + primal_tolerance(tolerance, hi) {
                worst.offer(u - hi, Change::Input { index: i, state: BoundState::AtUpper });
            } else if u < lo - primal_tolerance(tolerance, lo) {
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
                RowState::Free if value > hi + primal_tolerance(tolerance, hi) => (value - hi, RowState::AtUpper),
                RowState::Free if value < lo - primal_tolerance(tolerance, lo) => (lo - value, RowState::AtLower),
                RowState::AboveUpper if value < hi - primal_tolerance(tolerance, hi) => (hi - value, RowState::AtUpper),
                RowState::BelowLower if value > lo + primal_tolerance(tolerance, lo) => (value - lo, RowState::AtLower),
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
    /// inconsistent there: an input is freed, a soft row moved to the piece its value lies in (beyond its
    /// bound, where the penalty then applies, or inside). Returns whether one was changed.
    fn move_failed_dependent_equalities(&self, data: &CondensedData, guess: &mut ActiveSet, tolerance: f64) -> bool {
        let mut moved = false;
        for (e, eq) in self.equalities.iter().enumerate() {
            if !self.dependent[e] {
                continue;
            }
            let (residual, bound, change) = match *eq {
                Equality::Input { index, value } => {
                    (self.solution[index] - value, value, Change::Input { index, state: BoundState::Free })
                }
                Equality::Row { index, value } => {
                    let row_value = dot(data.row(index), &self.solution, data.row_len[index]) + data.row_offset[index];
                    let state = if row_value > data.row_upper[index] {
                        RowState::AboveUpper
                    } else if row_value < data.row_lower[index] {
                        RowState::BelowLower
                    } else {
                        RowState::Free
                    };
                    (row_value - data.row_offset[index] - value, value, Change::Row { index, state })
                }
            };
            if residual.abs() > primal_tolerance(tolerance, bound) {
                change.apply(guess);
                moved = true;
            }
        }
        moved
    }
}
