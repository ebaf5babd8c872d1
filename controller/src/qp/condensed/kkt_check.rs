//! The acceptance test of a condensed solution: the KKT conditions of the condensed problem (slacks
//! minimised out) measured on the solution and its multipliers alone, independently of how a solver
//! found them, so a solution counts only once they hold.
//!
//! One tolerance rule throughout ([`tolerance_at`]): `tolerance` per unit of the magnitude a quantity is
//! compared with, plus one. Primal values are compared with their bounds, stationarity with its largest
//! term, a multiplier with the multiplier its side's penalty asks for at a value within the primal
//! tolerance. Every value must be finite and every bound a valid one (each comparison is written so that a
//! NaN fails it).

use super::CondensedData;
use crate::qp::dense::dots;

/// `tolerance * (1 + |magnitude|)`.
pub(super) fn tolerance_at(tolerance: f64, magnitude: f64) -> f64 {
    tolerance * (1.0 + magnitude.abs())
}

/// A multiplier candidate for the optimum of the condensed problem: `input_multipliers[i]` of the input
/// bounds (positive at the upper one, negative at the lower), `row_multipliers[r]` of the soft rows (the
/// same signs), in the Lagrangian `H u + f + y_inputs + sum_r y_r g_r = 0`.
pub(super) struct Candidate<'a> {
    pub inputs: &'a [f64],
    pub input_multipliers: &'a [f64],
    pub row_multipliers: &'a [f64],
    /// `g_r'u` of every row at `inputs` where the caller has computed them already
    /// ([`CondensedData::row_values`], the products the check would compute); `None`: the check does.
    pub row_values: Option<&'a [f64]>,
}

/// Whether `candidate` is the optimum of `data` to `tolerance`. `scratch` holds `2n + m` values.
pub(super) fn optimality_holds(
    data: &CondensedData,
    candidate: &Candidate<'_>,
    tolerance: f64,
    scratch: &mut [f64],
) -> bool {
    let n = data.n;
    let Candidate { inputs: u, input_multipliers, row_multipliers, row_values } = *candidate;
    if !u.iter().chain(input_multipliers).chain(row_multipliers).all(|v| v.is_finite()) {
        return false;
    }
    let (curvature, rest) = scratch.split_at_mut(n);
    let (constraints, computed) = rest.split_at_mut(n);
    dots(|i| &data.hessian[i * n..], |_| n, u, curvature);
    let row_values: &[f64] = match row_values {
        Some(values) => values,
        None => {
            let computed = &mut computed[..data.n_rows()];
            data.row_values(u, computed);
            computed
        }
    };
    constraints.copy_from_slice(input_multipliers);
    for (r, &y) in row_multipliers.iter().enumerate() {
        if y != 0.0 {
            for (c, g) in constraints.iter_mut().zip(&data.row(r)[..data.row_len[r]]) {
                *c += y * g;
            }
        }
    }
    // f64::max would drop a NaN: every comparison below is written so that a NaN fails it.
    let largest = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| if x.abs() > m { x.abs() } else { m });
    let scale = largest(curvature).max(largest(&data.gradient)).max(largest(constraints));
    let stationary_within = tolerance_at(tolerance, scale);
    if !(0..n).all(|i| (curvature[i] + data.gradient[i] + constraints[i]).abs() <= stationary_within) {
        return false;
    }
    // A bound that is NaN or infinite the wrong way round describes no feasible set the solvers know.
    let bounds_valid =
        |lo: f64, hi: f64| !(lo.is_nan() || hi.is_nan() || lo == f64::INFINITY || hi == f64::NEG_INFINITY);
    let input_dual_tolerance = stationary_within;
    let inputs_hold = (0..n).all(|i| {
        let y = input_multipliers[i];
        let (upper, lower) = (y.max(0.0), (-y).max(0.0));
        let hard = |excess: f64, bound: f64, multiplier: f64| {
            if bound.is_infinite() {
                return multiplier <= input_dual_tolerance;
            }
            let primal = tolerance_at(tolerance, bound);
            excess <= primal && (multiplier <= input_dual_tolerance || excess >= -primal)
        };
        bounds_valid(data.lower[i], data.upper[i])
            && hard(u[i] - data.upper[i], data.upper[i], upper)
            && hard(data.lower[i] - u[i], data.lower[i], lower)
    });
    inputs_hold
        && (0..data.n_rows()).all(|r| {
            let (g, len) = (data.row(r), data.row_len[r]);
            let value = row_values[r] + data.row_offset[r];
            if !value.is_finite() || !bounds_valid(data.row_lower[r], data.row_upper[r]) {
                return false;
            }
            // A row no input moves has a constant penalty: its multiplier is immaterial.
            if g[..len].iter().all(|&x| x == 0.0) {
                return true;
            }
            let y = row_multipliers[r];
            let soft = |excess: f64, bound: f64, multiplier: f64| {
                soft_side_holds(excess, multiplier, data.penalty_linear[r], data.penalty_quadratic[r], tolerance, bound)
            };
            soft(value - data.row_upper[r], data.row_upper[r], y.max(0.0))
                && soft(data.row_lower[r] - value, data.row_lower[r], (-y).max(0.0))
        })
}

/// One side of a soft row, `excess = value - bound` (for a lower side `bound - value`), penalty
/// `l d + q d^2` on `d = max(0, excess)`: the multiplier must lie in the subdifferential `[0, l]` at
/// `excess = 0`, be `l + 2q excess` beyond, `0` inside, for some excess within the primal tolerance, to
/// the multiplier's own tolerance. An absent side (infinite bound) asks for a zero multiplier.
fn soft_side_holds(excess: f64, multiplier: f64, linear: f64, quadratic: f64, tolerance: f64, bound: f64) -> bool {
    if bound.is_infinite() {
        return multiplier == 0.0;
    }
    let primal = tolerance_at(tolerance, bound);
    let dual = tolerance_at(tolerance, linear + 2.0 * quadratic * excess.max(0.0));
    let least = if excess - primal > 0.0 { linear + 2.0 * quadratic * (excess - primal) } else { 0.0 };
    let most = if excess + primal >= 0.0 { linear + 2.0 * quadratic * (excess + primal) } else { 0.0 };
    multiplier >= least - dual && multiplier <= most + dual
}
