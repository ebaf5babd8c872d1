//! Mehrotra's (1992) predictor-corrector primal-dual interior point on the condensed problem.
//!
//! Every one-sided constraint is written `a'u + t = b`, `t >= 0`, multiplier `lambda >= 0`; a soft side
//! has `a'u - s + t = b` with its own slack `s >= 0` (multiplier `nu`) and the penalty `l s + q s^2`. The
//! slack, `t` and the multipliers are eliminated per side in closed form, so each iteration factors one
//! dense `n x n` matrix `H + sum_sides omega a a'` (one Cholesky, reused by predictor and corrector).
//! Side `2i` of an input or row is its upper bound (`a = +g`), side `2i + 1` its lower bound (`a = -g`).

use super::active_set::{ActiveSet, BoundState, RowState};
use super::CondensedData;
use crate::qp::dense::{add_rank_one_lower, dots, CholeskyFactor};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum IpmStatus {
    Solved,
    Running,
    NumericalError,
}

/// Fraction of the step to the boundary that is taken.
const STEP_TO_BOUNDARY: f64 = 0.99;

/// Primal-dual variables of one one-sided constraint (a side of a hard input bound or of a soft row),
/// stored together so an iteration touches one cache line per side.
#[derive(Debug, Clone, Copy, Default)]
struct Side {
    present: bool,
    t: f64,
    lambda: f64,
    /// Soft sides only: the slack `s` and its multiplier `nu` (unused for hard sides).
    s: f64,
    nu: f64,
    /// Primal residual `a'u (- s) + t - b` and, for soft sides, the slack's stationarity `l + 2qs - lambda - nu`.
    primal_residual: f64,
    slack_residual: f64,
    dt: f64,
    dlambda: f64,
    ds: f64,
    dnu: f64,
    /// Per-iteration constants (computed once in `factorise`, so the directions need no division):
    /// `1 / lambda`, `1 / s`, `w = lambda / t`; for soft sides `omega = w D / (D + w)` and
    /// `ratio = w / (D + w)` with `D = 2q + nu / s` (hard sides: `omega = w`).
    inv_lambda: f64,
    inv_s: f64,
    w: f64,
    omega: f64,
    ratio: f64,
    /// Affine-scaling direction (kept for the corrector's second-order term).
    dt_aff: f64,
    dlambda_aff: f64,
    ds_aff: f64,
    dnu_aff: f64,
}

/// Workspace of the interior point, sized once.
#[derive(Debug, Clone)]
pub(super) struct InteriorPoint {
    n: usize,
    u: Vec<f64>,
    du: Vec<f64>,
    dual_residual: Vec<f64>,
    rhs: Vec<f64>,
    factor: CholeskyFactor,
    /// `g_r'u` and `g_r'du` of every soft row.
    row_value: Vec<f64>,
    row_step: Vec<f64>,
    mu: f64,
    inputs: Vec<Side>,
    rows: Vec<Side>,
}

/// `(sign, b)` of side `side` of an element with value `v = g'u + offset` and bounds `[lo, hi]`:
/// the side reads `sign * g'u (+ ...) <= b`.
fn side_bound(side: usize, offset: f64, lo: f64, hi: f64) -> (f64, f64) {
    if side.is_multiple_of(2) {
        (1.0, hi - offset)
    } else {
        (-1.0, offset - lo)
    }
}

impl InteriorPoint {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            u: vec![0.0; n],
            du: vec![0.0; n],
            dual_residual: vec![0.0; n],
            rhs: vec![0.0; n],
            factor: CholeskyFactor::new(n),
            row_value: vec![0.0; m],
            row_step: vec![0.0; m],
            mu: f64::INFINITY,
            inputs: vec![Side::default(); 2 * n],
            rows: vec![Side::default(); 2 * m],
        }
    }

    /// The active set of the current iterate: a side is active where its slack `t` is below its
    /// multiplier, and a soft side beyond its bound where its slack `s` exceeds the slack's multiplier.
    pub fn active_set(&self, data: &CondensedData, out: &mut ActiveSet) {
        for i in 0..data.n {
            let active = |side: usize| self.inputs[side].present && self.inputs[side].t < self.inputs[side].lambda;
            out.inputs[i] = if active(2 * i) {
                BoundState::AtUpper
            } else if active(2 * i + 1) {
                BoundState::AtLower
            } else {
                BoundState::Free
            };
        }
        let rows = &self.rows;
        for r in 0..data.n_rows() {
            let active = |side: usize| rows[side].present && rows[side].t < rows[side].lambda;
            let beyond = |side: usize| rows[side].s > rows[side].nu;
            out.rows[r] = match (active(2 * r), active(2 * r + 1)) {
                (true, _) if beyond(2 * r) => RowState::AboveUpper,
                (true, _) => RowState::AtUpper,
                (_, true) if beyond(2 * r + 1) => RowState::BelowLower,
                (_, true) => RowState::AtLower,
                _ => RowState::Free,
            };
        }
    }

    /// Starts from a standard cold point.
    pub fn start(&mut self, data: &CondensedData) {
        self.initialise(data);
    }

    /// Checks convergence at the current iterate and, unless converged, takes one predictor-corrector
    /// step. Residuals are measured relative to the problem data (bounds; gradient and penalties).
    pub fn iterate(&mut self, data: &CondensedData, tolerance: f64) -> IpmStatus {
        let (primal, dual, mu) = self.residuals(data);
        if !(primal.is_finite() && dual.is_finite() && mu.is_finite()) {
            return IpmStatus::NumericalError;
        }
        let largest = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let scale_primal = 1.0 + largest(&data.upper).max(largest(&data.lower)).max(largest(&data.row_offset));
        let scale_dual =
            1.0 + largest(&data.gradient).max(largest(&data.penalty_linear)).max(largest(&data.penalty_quadratic));
        self.mu = mu;
        if primal <= tolerance * scale_primal && dual <= tolerance * scale_dual && mu <= tolerance * scale_dual {
            return IpmStatus::Solved;
        }
        if !self.factorise(data) {
            return IpmStatus::NumericalError;
        }
        // Predictor (affine scaling), then the corrector with centring sigma = (mu_aff / mu)^3.
        self.direction(data, 0.0, false);
        let alpha_aff = self.max_step();
        let mu_aff = self.complementarity_after(alpha_aff);
        let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
        self.keep_affine_direction();
        self.direction(data, sigma * mu, true);
        let alpha = (STEP_TO_BOUNDARY * self.max_step()).min(1.0);
        self.take_step(alpha);
        IpmStatus::Running
    }

    /// Mean complementarity of the iterate last checked by [`iterate`](Self::iterate).
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// Cold start: `u` at the centre of (or 0 inside) its box; every soft side with `s = 1` and
    /// `lambda = nu = (l + 2q) / 2`, so the slack's stationarity holds and its two complementarity pairs
    /// start balanced (an unbalanced start, `lambda = 1`, `nu ~ l + 2q`, needs more iterations).
    fn initialise(&mut self, data: &CondensedData) {
        for i in 0..self.n {
            let (lo, hi) = (data.lower[i], data.upper[i]);
            self.u[i] = if lo < 0.0 && hi > 0.0 { 0.0 } else { 0.5 * (lo + hi) };
        }
        data.row_values(&self.u, &mut self.row_value);
        for r in 0..data.n_rows() {
            for side in [2 * r, 2 * r + 1] {
                let (sign, b) = side_bound(side, data.row_offset[r], data.row_lower[r], data.row_upper[r]);
                let p = &mut self.rows;
                p[side].present = b.is_finite();
                p[side].s = 1.0;
                let total = data.penalty_linear[r] + 2.0 * data.penalty_quadratic[r];
                p[side].lambda = 0.5 * total;
                p[side].nu = 0.5 * total;
                p[side].t = if b.is_finite() { (b - sign * self.row_value[r] + p[side].s).max(1.0) } else { 1.0 };
            }
        }
        for (i, side) in (0..2 * self.n).map(|side| (side / 2, side)) {
            let (sign, b) = side_bound(side, 0.0, data.lower[i], data.upper[i]);
            let p = &mut self.inputs;
            p[side].present = b.is_finite();
            p[side].t = (b - sign * self.u[i]).max(1.0);
            p[side].lambda = 1.0;
        }
    }

    /// Updates every residual; returns the largest primal and dual residual and the mean complementarity.
    fn residuals(&mut self, data: &CondensedData) -> (f64, f64, f64) {
        let n = self.n;
        let mut primal = 0.0f64;
        let mut complementarity = 0.0;
        let mut pairs = 0usize;
        dots(|i| &data.hessian[i * n..], |_| n, &self.u, &mut self.dual_residual);
        for (d, g) in self.dual_residual.iter_mut().zip(&data.gradient) {
            *d += g;
        }
        for side in 0..2 * n {
            let p = &mut self.inputs;
            if !p[side].present {
                continue;
            }
            let i = side / 2;
            let (sign, b) = side_bound(side, 0.0, data.lower[i], data.upper[i]);
            p[side].primal_residual = sign * self.u[i] + p[side].t - b;
            primal = primal.max(p[side].primal_residual.abs());
            self.dual_residual[i] += sign * p[side].lambda;
            complementarity += p[side].t * p[side].lambda;
            pairs += 1;
        }
        data.row_values(&self.u, &mut self.row_value);
        for r in 0..data.n_rows() {
            let mut multiplier = 0.0;
            for side in [2 * r, 2 * r + 1] {
                let p = &mut self.rows;
                if !p[side].present {
                    continue;
                }
                let (sign, b) = side_bound(side, data.row_offset[r], data.row_lower[r], data.row_upper[r]);
                p[side].primal_residual = sign * self.row_value[r] - p[side].s + p[side].t - b;
                p[side].slack_residual =
                    data.penalty_linear[r] + 2.0 * data.penalty_quadratic[r] * p[side].s - p[side].lambda - p[side].nu;
                primal = primal.max(p[side].primal_residual.abs());
                multiplier += sign * p[side].lambda;
                complementarity += p[side].t * p[side].lambda + p[side].s * p[side].nu;
                pairs += 2;
            }
            if multiplier != 0.0 {
                for (d, g) in self.dual_residual.iter_mut().zip(&data.row(r)[..data.row_len[r]]) {
                    *d += multiplier * g;
                }
            }
        }
        let slack_dual =
            self.rows.iter().filter(|side| side.present).fold(0.0f64, |m, side| m.max(side.slack_residual.abs()));
        let dual = self.dual_residual.iter().fold(slack_dual, |m, d| m.max(d.abs()));
        (primal, dual, if pairs > 0 { complementarity / pairs as f64 } else { 0.0 })
    }

    /// Computes the per-side weights and factors `H + sum omega a a'` at the current iterate.
    fn factorise(&mut self, data: &CondensedData) -> bool {
        let n = self.n;
        let matrix = self.factor.matrix_mut();
        matrix.copy_from_slice(&data.hessian);
        let p = &mut self.inputs;
        for side in 0..2 * n {
            if p[side].present {
                p[side].inv_lambda = 1.0 / p[side].lambda;
                p[side].w = p[side].lambda / p[side].t;
                p[side].omega = p[side].w;
                matrix[(side / 2) * (n + 1)] += p[side].w;
            }
        }
        for r in 0..data.n_rows() {
            let mut weight = 0.0;
            let p = &mut self.rows;
            for side in [2 * r, 2 * r + 1] {
                if !p[side].present {
                    continue;
                }
                p[side].inv_lambda = 1.0 / p[side].lambda;
                p[side].inv_s = 1.0 / p[side].s;
                let w = p[side].lambda / p[side].t;
                let d = 2.0 * data.penalty_quadratic[r] + p[side].nu * p[side].inv_s;
                let inv_sum = 1.0 / (d + w);
                p[side].w = w;
                p[side].omega = w * d * inv_sum;
                p[side].ratio = w * inv_sum;
                weight += p[side].omega;
            }
            if weight > 0.0 {
                add_rank_one_lower(matrix, n, weight, data.row(r), data.row_len[r]);
            }
        }
        self.factor.factorise()
    }

    /// Newton direction with complementarity target `target` (0 = affine); the corrector adds the affine
    /// direction's second-order term. Per side: `rho = r_p - r_ct / lambda`, `kappa = r_s + r_cs / s`;
    /// `dlambda = omega (a'du + rho) + ratio kappa`, `ds = (w (a'du + rho) - kappa) / (D + w)`.
    fn direction(&mut self, data: &CondensedData, target: f64, corrector: bool) {
        let n = self.n;
        for (r, d) in self.rhs.iter_mut().zip(&self.dual_residual) {
            *r = -d;
        }
        // Complementarity residuals and rho / kappa, kept in dt / ds until the recovery below.
        for (p, soft) in [(&mut self.inputs, false), (&mut self.rows, true)] {
            for side in 0..p.len() {
                if !p[side].present {
                    continue;
                }
                let second_order = if corrector { p[side].dt_aff * p[side].dlambda_aff } else { 0.0 };
                let rc_t = p[side].t * p[side].lambda - target + second_order;
                p[side].dt = p[side].primal_residual - rc_t * p[side].inv_lambda; // rho
                if soft {
                    let second_order = if corrector { p[side].ds_aff * p[side].dnu_aff } else { 0.0 };
                    let rc_s = p[side].s * p[side].nu - target + second_order;
                    p[side].dnu = rc_s; // kept for the recovery of dnu
                    p[side].ds = p[side].slack_residual + rc_s * p[side].inv_s; // kappa
                    p[side].dlambda = rc_t; // kept for the recovery of dt
                } else {
                    p[side].dlambda = rc_t;
                }
            }
        }
        for side in 0..2 * n {
            let p = &self.inputs;
            if p[side].present {
                let sign = if side % 2 == 0 { 1.0 } else { -1.0 };
                self.rhs[side / 2] -= sign * p[side].omega * p[side].dt;
            }
        }
        for r in 0..data.n_rows() {
            let p = &self.rows;
            let mut coefficient = 0.0;
            for (side, sign) in [(2 * r, 1.0), (2 * r + 1, -1.0)] {
                if p[side].present {
                    coefficient += sign * (p[side].omega * p[side].dt + p[side].ratio * p[side].ds);
                }
            }
            if coefficient != 0.0 {
                for (h, g) in self.rhs.iter_mut().zip(&data.row(r)[..data.row_len[r]]) {
                    *h -= coefficient * g;
                }
            }
        }
        self.du.copy_from_slice(&self.rhs);
        self.factor.solve(&mut self.du);

        let p = &mut self.inputs;
        for side in 0..2 * n {
            if !p[side].present {
                continue;
            }
            let sign = if side % 2 == 0 { 1.0 } else { -1.0 };
            let (rho, rc_t) = (p[side].dt, p[side].dlambda);
            let a_du = sign * self.du[side / 2];
            p[side].dlambda = p[side].w * (a_du + rho);
            p[side].dt = (-rc_t - p[side].t * p[side].dlambda) * p[side].inv_lambda;
        }
        data.row_values(&self.du, &mut self.row_step);
        for r in 0..data.n_rows() {
            let p = &mut self.rows;
            for (side, sign) in [(2 * r, 1.0), (2 * r + 1, -1.0)] {
                if !p[side].present {
                    continue;
                }
                let (rho, kappa, rc_t, rc_s) = (p[side].dt, p[side].ds, p[side].dlambda, p[side].dnu);
                let a_du = sign * self.row_step[r] + rho;
                p[side].dlambda = p[side].omega * a_du + p[side].ratio * kappa;
                // (D + w)^-1 = ratio / w.
                p[side].ds = (p[side].w * a_du - kappa) * p[side].ratio / p[side].w;
                p[side].dt = (-rc_t - p[side].t * p[side].dlambda) * p[side].inv_lambda;
                p[side].dnu = (-rc_s - p[side].nu * p[side].ds) * p[side].inv_s;
            }
        }
    }

    fn keep_affine_direction(&mut self) {
        for side in self.inputs.iter_mut().chain(self.rows.iter_mut()) {
            (side.dt_aff, side.dlambda_aff, side.ds_aff, side.dnu_aff) = (side.dt, side.dlambda, side.ds, side.dnu);
        }
    }

    /// Largest step in `(0, 1]` keeping every `t`, `lambda`, `s`, `nu` non-negative.
    fn max_step(&self) -> f64 {
        let mut alpha = 1.0f64;
        let mut limit = |value: f64, step: f64| {
            if step < 0.0 {
                alpha = alpha.min(-value / step);
            }
        };
        for (p, soft) in [(&self.inputs, false), (&self.rows, true)] {
            for side in 0..p.len() {
                if !p[side].present {
                    continue;
                }
                limit(p[side].t, p[side].dt);
                limit(p[side].lambda, p[side].dlambda);
                if soft {
                    limit(p[side].s, p[side].ds);
                    limit(p[side].nu, p[side].dnu);
                }
            }
        }
        alpha
    }

    /// Mean complementarity after a step of `alpha` along the current direction.
    fn complementarity_after(&self, alpha: f64) -> f64 {
        let mut total = 0.0;
        let mut pairs = 0usize;
        for (p, soft) in [(&self.inputs, false), (&self.rows, true)] {
            for side in 0..p.len() {
                if !p[side].present {
                    continue;
                }
                total += (p[side].t + alpha * p[side].dt) * (p[side].lambda + alpha * p[side].dlambda);
                pairs += 1;
                if soft {
                    total += (p[side].s + alpha * p[side].ds) * (p[side].nu + alpha * p[side].dnu);
                    pairs += 1;
                }
            }
        }
        if pairs > 0 {
            total / pairs as f64
        } else {
            0.0
        }
    }

    fn take_step(&mut self, alpha: f64) {
        for (u, du) in self.u.iter_mut().zip(&self.du) {
            *u += alpha * du;
        }
        for (p, soft) in [(&mut self.inputs, false), (&mut self.rows, true)] {
            for side in 0..p.len() {
                if !p[side].present {
                    continue;
                }
                p[side].t += alpha * p[side].dt;
                p[side].lambda += alpha * p[side].dlambda;
                if soft {
                    p[side].s += alpha * p[side].ds;
                    p[side].nu += alpha * p[side].dnu;
                }
            }
        }
    }
}
