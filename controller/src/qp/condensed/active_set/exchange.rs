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
    /// The solve's own equations do not hold (a non-finite value, or stationarity or a kept equality off
    /// by more than the tolerance): nothing can be concluded from its multipliers or bounds.
    Unreliable,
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

/// The one tolerance rule of the check: `tolerance` per unit of the magnitude a quantity is compared
/// with (a bound for feasibility, a slack penalty or the gradient's scale for a multiplier, the largest
/// term of the stationarity equation for its residual), plus one.
fn tolerance_at(tolerance: f64, magnitude: f64) -> f64 {
    tolerance * (1.0 + magnitude.abs())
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
        let Some(dual_scale) = self.kkt_equalities_hold(data, tolerance) else {
            return Check::Unreliable;
        };
        let worst_multiplier = self.worst_multiplier(data, guess, tolerance, dual_scale);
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

    /// The equations the solve itself must satisfy, measured rather than assumed (a nearly dependent set
    /// of equalities makes the range-space solve lose digits): stationarity `M u + f~ + C'y = 0` to the
    /// tolerance per unit of its largest term, each kept equality `c_e'u = d_e` to the tolerance of its
    /// bound, and every input, multiplier and row value finite (NaN would pass every later comparison).
    /// Returns the stationarity equation's scale (the multipliers' tolerance is relative to it), or `None`.
    fn kkt_equalities_hold(&mut self, data: &CondensedData, tolerance: f64) -> Option<f64> {
        let n = self.n;
        if !self.solution.iter().chain(&self.multipliers[..self.equalities.len()]).all(|v| v.is_finite()) {
            return None;
        }
        // M u = L (L' u), with the factor of M = H + the penalties of the rows beyond their bounds.
        for j in 0..n {
            self.scratch[j] = dot(&self.factor[j * n + j..(j + 1) * n], &self.solution[j..], n - j);
        }
        self.residual.fill(0.0);
        for j in 0..n {
            let w = self.scratch[j];
            for (r, l) in self.residual[j..].iter_mut().zip(&self.factor[j * n + j..(j + 1) * n]) {
                *r += l * w;
            }
        }
        let curvature = self.residual.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let linear = self.gradient.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        // + C'y, and each kept equality's residual.
        self.scratch.fill(0.0);
        for (e, eq) in self.equalities.iter().enumerate() {
            let y = self.multipliers[e];
            let (value, target) = match *eq {
                Equality::Input { index, value } => {
                    self.scratch[index] += y;
                    (self.solution[index], value)
                }
                Equality::Row { index, value } => {
                    let g = &data.row(index)[..data.row_len[index]];
                    for (c, gi) in self.scratch.iter_mut().zip(g) {
                        *c += y * gi;
                    }
                    (dot(g, &self.solution, g.len()), value)
                }
            };
            if !self.dependent[e] && (value - target).abs() > tolerance_at(tolerance, target) {
                return None;
            }
        }
        let constraints = self.scratch.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let scale = curvature.max(linear).max(constraints);
        let stationarity = self
            .residual
            .iter()
            .zip(&self.gradient)
            .zip(&self.scratch)
            .fold(0.0_f64, |m, ((mu, f), cy)| m.max((mu + f + cy).abs()));
        let rows_finite = (0..data.n_rows())
            .all(|r| (dot(data.row(r), &self.solution, data.row_len[r]) + data.row_offset[r]).is_finite());
        (stationarity <= tolerance_at(tolerance, scale) && rows_finite).then_some(scale)
    }

    /// Multipliers of the kept equalities (Lagrangian `M u + f~ + C'y`): `y >= 0` at an upper bound,
    /// `<= 0` at a lower one, and a soft row's `|y| <= l` (beyond it the slack pays off); an input's
    /// tolerance is relative to the stationarity equation's scale, a row's to its slack penalty.
    fn worst_multiplier(&self, data: &CondensedData, guess: &ActiveSet, tolerance: f64, dual_scale: f64) -> Worst {
        let mut worst = Worst::default();
        for (e, eq) in self.equalities.iter().enumerate() {
            if self.dependent[e] {
                continue;
            }
            let y = self.multipliers[e];
            match *eq {
                Equality::Input { index, .. } => {
                    let sign = if guess.inputs[index] == BoundState::AtUpper { 1.0 } else { -1.0 };
                    if sign * y < -tolerance_at(tolerance, dual_scale) {
                        worst.offer(-sign * y, Change::Input { index, state: BoundState::Free });
                    }
                }
                Equality::Row { index, .. } => {
                    let upper = guess.rows[index] == RowState::AtUpper;
                    let multiplier = if upper { y } else { -y };
                    let cap = data.penalty_linear[index];
                    let slack_tol = tolerance_at(tolerance, cap);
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
            if u > hi + tolerance_at(tolerance, hi) {
                worst.offer(u - hi, Change::Input { index: i, state: BoundState::AtUpper });
            } else if u < lo - tolerance_at(tolerance, lo) {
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
                RowState::Free if value > hi + tolerance_at(tolerance, hi) => (value - hi, RowState::AtUpper),
                RowState::Free if value < lo - tolerance_at(tolerance, lo) => (lo - value, RowState::AtLower),
                RowState::AboveUpper if value < hi - tolerance_at(tolerance, hi) => (hi - value, RowState::AtUpper),
                RowState::BelowLower if value > lo + tolerance_at(tolerance, lo) => (value - lo, RowState::AtLower),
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
            if residual.abs() > tolerance_at(tolerance, bound) {
                change.apply(guess);
                moved = true;
            }
        }
        moved
    }
}
