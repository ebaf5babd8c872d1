//! Mehrotra's (1992) predictor-corrector primal-dual interior point on the condensed problem.
//!
//! Every one-sided constraint is written `a'u + t = b`, `t >= 0`, multiplier `lambda >= 0`; a soft side
//! has `a'u - s + t = b` with its own slack `s >= 0` (multiplier `nu`) and the penalty `l s + q s^2`. The
//! slack, `t` and the multipliers are eliminated per side in closed form, so each iteration factors one
//! dense `n x n` matrix `H + sum_sides omega a a'` (one Cholesky, reused by predictor and corrector).
//! Side `2i` of an input or row is its upper bound (`a = +g`), side `2i + 1` its lower bound (`a = -g`).

use super::active_set::{ActiveSet, BoundState, RowState};
use super::CondensedData;
use crate::qp::dense::{add_rank_one_lower, cholesky_in_place, cholesky_solve, dot};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum IpmStatus {
    Solved,
    Running,
    NumericalError,
}

/// Fraction of the step to the boundary that is taken.
const STEP_TO_BOUNDARY: f64 = 0.99;

/// Primal-dual variables of the one-sided constraints of one kind (hard input bounds or soft rows).
#[derive(Debug, Clone)]
struct Sides {
    present: Vec<bool>,
    t: Vec<f64>,
    lambda: Vec<f64>,
    /// Soft sides only: the slack `s` and its multiplier `nu` (unused for hard sides).
    s: Vec<f64>,
    nu: Vec<f64>,
    /// Primal residual `a'u (- s) + t - b` and, for soft sides, the slack's stationarity `l + 2qs - lambda - nu`.
    primal_residual: Vec<f64>,
    slack_residual: Vec<f64>,
    dt: Vec<f64>,
    dlambda: Vec<f64>,
    ds: Vec<f64>,
    dnu: Vec<f64>,
    /// Per-iteration constants (computed once in `factorise`, so the directions need no division):
    /// `1 / lambda`, `1 / s`, `w = lambda / t`; for soft sides `omega = w D / (D + w)` and
    /// `ratio = w / (D + w)` with `D = 2q + nu / s` (hard sides: `omega = w`).
    inv_lambda: Vec<f64>,
    inv_s: Vec<f64>,
    w: Vec<f64>,
    omega: Vec<f64>,
    ratio: Vec<f64>,
    /// Affine-scaling direction (kept for the corrector's second-order term).
    dt_aff: Vec<f64>,
    dlambda_aff: Vec<f64>,
    ds_aff: Vec<f64>,
    dnu_aff: Vec<f64>,
}

impl Sides {
    fn new(count: usize) -> Self {
        let z = || vec![0.0; count];
        Self {
            present: vec![false; count],
            t: z(),
            lambda: z(),
            s: z(),
            nu: z(),
            primal_residual: z(),
            slack_residual: z(),
            dt: z(),
            dlambda: z(),
            ds: z(),
            dnu: z(),
            inv_lambda: z(),
            inv_s: z(),
            w: z(),
            omega: z(),
            ratio: z(),
            dt_aff: z(),
            dlambda_aff: z(),
            ds_aff: z(),
            dnu_aff: z(),
        }
    }
}

/// Workspace of the interior point, sized once.
#[derive(Debug, Clone)]
pub(super) struct InteriorPoint {
    n: usize,
    u: Vec<f64>,
    du: Vec<f64>,
    dual_residual: Vec<f64>,
    rhs: Vec<f64>,
    factor: Vec<f64>,
    /// `g_r'u` and `g_r'du` of every soft row.
    row_value: Vec<f64>,
    row_step: Vec<f64>,
    mu: f64,
    inputs: Sides,
    rows: Sides,
}

/// `(sign, b)` of side `side` of an element with value `v = g'u + offset` and bounds `[lo, hi]`:
/// the side reads `sign * g'u (+ ...) <= b`.
fn side_bound(side: usize, offset: f64, lo: f64, hi: f64) -> (f64, f64) {
    if side % 2 == 0 { (1.0, hi - offset) } else { (-1.0, offset - lo) }
}

impl InteriorPoint {
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            u: vec![0.0; n],
            du: vec![0.0; n],
            dual_residual: vec![0.0; n],
            rhs: vec![0.0; n],
            factor: vec![0.0; n * n],
            row_value: vec![0.0; m],
            row_step: vec![0.0; m],
            mu: f64::INFINITY,
            inputs: Sides::new(2 * n),
            rows: Sides::new(2 * m),
        }
    }

    /// The active set of the current iterate: a side is active where its slack `t` is below its
    /// multiplier, and a soft side beyond its bound where its slack `s` exceeds the slack's multiplier.
    pub fn active_set(&self, data: &CondensedData, out: &mut ActiveSet) {
        for i in 0..data.n {
            let active = |side: usize| self.inputs.present[side] && self.inputs.t[side] < self.inputs.lambda[side];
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
            let active = |side: usize| rows.present[side] && rows.t[side] < rows.lambda[side];
            let beyond = |side: usize| rows.s[side] > rows.nu[side];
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
        let scale_dual = 1.0 + largest(&data.gradient).max(largest(&data.penalty_linear)).max(largest(&data.penalty_quadratic));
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
    /// start balanced (a start with `lambda = 1`, `nu ~ l + 2q` took ~30 % more iterations here).
    fn initialise(&mut self, data: &CondensedData) {
        for i in 0..self.n {
            let (lo, hi) = (data.lower[i], data.upper[i]);
            self.u[i] = if lo < 0.0 && hi > 0.0 { 0.0 } else { 0.5 * (lo + hi) };
        }
        for r in 0..data.n_rows() {
            self.row_value[r] = dot(data.row(r), &self.u, data.row_len[r]);
            for side in [2 * r, 2 * r + 1] {
                let (sign, b) = side_bound(side, data.row_offset[r], data.row_lower[r], data.row_upper[r]);
                let p = &mut self.rows;
                p.present[side] = b.is_finite();
                p.s[side] = 1.0;
                let total = data.penalty_linear[r] + 2.0 * data.penalty_quadratic[r];
                p.lambda[side] = 0.5 * total;
                p.nu[side] = 0.5 * total;
                p.t[side] = if b.is_finite() { (b - sign * self.row_value[r] + p.s[side]).max(1.0) } else { 1.0 };
            }
        }
        for (i, side) in (0..2 * self.n).map(|side| (side / 2, side)) {
            let (sign, b) = side_bound(side, 0.0, data.lower[i], data.upper[i]);
            let p = &mut self.inputs;
            p.present[side] = b.is_finite();
            p.t[side] = (b - sign * self.u[i]).max(1.0);
            p.lambda[side] = 1.0;
        }
    }

    /// Updates every residual; returns the largest primal and dual residual and the mean complementarity.
    fn residuals(&mut self, data: &CondensedData) -> (f64, f64, f64) {
        let n = self.n;
        let mut primal = 0.0f64;
        let mut complementarity = 0.0;
        let mut pairs = 0usize;
        for (i, d) in self.dual_residual.iter_mut().enumerate() {
            *d = data.gradient[i] + dot(&data.hessian[i * n..], &self.u, n);
        }
        for side in 0..2 * n {
            let p = &mut self.inputs;
            if !p.present[side] {
                continue;
            }
            let i = side / 2;
            let (sign, b) = side_bound(side, 0.0, data.lower[i], data.upper[i]);
            p.primal_residual[side] = sign * self.u[i] + p.t[side] - b;
            primal = primal.max(p.primal_residual[side].abs());
            self.dual_residual[i] += sign * p.lambda[side];
            complementarity += p.t[side] * p.lambda[side];
            pairs += 1;
        }
        for r in 0..data.n_rows() {
            self.row_value[r] = dot(data.row(r), &self.u, data.row_len[r]);
            let mut multiplier = 0.0;
            for side in [2 * r, 2 * r + 1] {
                let p = &mut self.rows;
                if !p.present[side] {
                    continue;
                }
                let (sign, b) = side_bound(side, data.row_offset[r], data.row_lower[r], data.row_upper[r]);
                p.primal_residual[side] = sign * self.row_value[r] - p.s[side] + p.t[side] - b;
                p.slack_residual[side] = data.penalty_linear[r] + 2.0 * data.penalty_quadratic[r] * p.s[side] - p.lambda[side] - p.nu[side];
                primal = primal.max(p.primal_residual[side].abs());
                multiplier += sign * p.lambda[side];
                complementarity += p.t[side] * p.lambda[side] + p.s[side] * p.nu[side];
                pairs += 2;
            }
            if multiplier != 0.0 {
                for (d, g) in self.dual_residual.iter_mut().zip(&data.row(r)[..data.row_len[r]]) {
                    *d += multiplier * g;
                }
            }
        }
        let slack_dual = self.rows.slack_residual.iter().zip(&self.rows.present).filter(|(_, &p)| p).fold(0.0f64, |m, (r, _)| m.max(r.abs()));
        let dual = self.dual_residual.iter().fold(slack_dual, |m, d| m.max(d.abs()));
        (primal, dual, if pairs > 0 { complementarity / pairs as f64 } else { 0.0 })
    }

    /// Computes the per-side weights and factors `H + sum omega a a'` at the current iterate.
    fn factorise(&mut self, data: &CondensedData) -> bool {
        let n = self.n;
        self.factor.copy_from_slice(&data.hessian);
        let p = &mut self.inputs;
        for side in 0..2 * n {
            if p.present[side] {
                p.inv_lambda[side] = 1.0 / p.lambda[side];
                p.w[side] = p.lambda[side] / p.t[side];
                p.omega[side] = p.w[side];
                self.factor[(side / 2) * (n + 1)] += p.w[side];
            }
        }
        for r in 0..data.n_rows() {
            let mut weight = 0.0;
            let p = &mut self.rows;
            for side in [2 * r, 2 * r + 1] {
                if !p.present[side] {
                    continue;
                }
                p.inv_lambda[side] = 1.0 / p.lambda[side];
                p.inv_s[side] = 1.0 / p.s[side];
                let w = p.lambda[side] / p.t[side];
                let d = 2.0 * data.penalty_quadratic[r] + p.nu[side] * p.inv_s[side];
                let inv_sum = 1.0 / (d + w);
                p.w[side] = w;
                p.omega[side] = w * d * inv_sum;
                p.ratio[side] = w * inv_sum;
                weight += p.omega[side];
            }
            if weight > 0.0 {
                add_rank_one_lower(&mut self.factor, n, weight, data.row(r), data.row_len[r]);
            }
        }
        cholesky_in_place(&mut self.factor, n)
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
            for side in 0..p.present.len() {
                if !p.present[side] {
                    continue;
                }
                let second_order = if corrector { p.dt_aff[side] * p.dlambda_aff[side] } else { 0.0 };
                let rc_t = p.t[side] * p.lambda[side] - target + second_order;
                p.dt[side] = p.primal_residual[side] - rc_t * p.inv_lambda[side]; // rho
                if soft {
                    let second_order = if corrector { p.ds_aff[side] * p.dnu_aff[side] } else { 0.0 };
                    let rc_s = p.s[side] * p.nu[side] - target + second_order;
                    p.dnu[side] = rc_s; // kept for the recovery of dnu
                    p.ds[side] = p.slack_residual[side] + rc_s * p.inv_s[side]; // kappa
                    p.dlambda[side] = rc_t; // kept for the recovery of dt
                } else {
                    p.dlambda[side] = rc_t;
                }
            }
        }
        for side in 0..2 * n {
            let p = &self.inputs;
            if p.present[side] {
                let sign = if side % 2 == 0 { 1.0 } else { -1.0 };
                self.rhs[side / 2] -= sign * p.omega[side] * p.dt[side];
            }
        }
        for r in 0..data.n_rows() {
            let p = &self.rows;
            let mut coefficient = 0.0;
            for (side, sign) in [(2 * r, 1.0), (2 * r + 1, -1.0)] {
                if p.present[side] {
                    coefficient += sign * (p.omega[side] * p.dt[side] + p.ratio[side] * p.ds[side]);
                }
            }
            if coefficient != 0.0 {
                for (h, g) in self.rhs.iter_mut().zip(&data.row(r)[..data.row_len[r]]) {
                    *h -= coefficient * g;
                }
            }
        }
        self.du.copy_from_slice(&self.rhs);
        cholesky_solve(&self.factor, n, &mut self.du);

        let p = &mut self.inputs;
        for side in 0..2 * n {
            if !p.present[side] {
                continue;
            }
            let sign = if side % 2 == 0 { 1.0 } else { -1.0 };
            let (rho, rc_t) = (p.dt[side], p.dlambda[side]);
            let a_du = sign * self.du[side / 2];
            p.dlambda[side] = p.w[side] * (a_du + rho);
            p.dt[side] = (-rc_t - p.t[side] * p.dlambda[side]) * p.inv_lambda[side];
        }
        for r in 0..data.n_rows() {
            self.row_step[r] = dot(data.row(r), &self.du, data.row_len[r]);
            let p = &mut self.rows;
            for (side, sign) in [(2 * r, 1.0), (2 * r + 1, -1.0)] {
                if !p.present[side] {
                    continue;
                }
                let (rho, kappa, rc_t, rc_s) = (p.dt[side], p.ds[side], p.dlambda[side], p.dnu[side]);
                let a_du = sign * self.row_step[r] + rho;
                p.dlambda[side] = p.omega[side] * a_du + p.ratio[side] * kappa;
                // (D + w)^-1 = ratio / w.
                p.ds[side] = (p.w[side] * a_du - kappa) * p.ratio[side] / p.w[side];
                p.dt[side] = (-rc_t - p.t[side] * p.dlambda[side]) * p.inv_lambda[side];
                p.dnu[side] = (-rc_s - p.nu[side] * p.ds[side]) * p.inv_s[side];
            }
        }
    }

    fn keep_affine_direction(&mut self) {
        for p in [&mut self.inputs, &mut self.rows] {
            p.dt_aff.copy_from_slice(&p.dt);
            p.dlambda_aff.copy_from_slice(&p.dlambda);
            p.ds_aff.copy_from_slice(&p.ds);
            p.dnu_aff.copy_from_slice(&p.dnu);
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
            for side in 0..p.present.len() {
                if !p.present[side] {
                    continue;
                }
                limit(p.t[side], p.dt[side]);
                limit(p.lambda[side], p.dlambda[side]);
                if soft {
                    limit(p.s[side], p.ds[side]);
                    limit(p.nu[side], p.dnu[side]);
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
            for side in 0..p.present.len() {
                if !p.present[side] {
                    continue;
                }
                total += (p.t[side] + alpha * p.dt[side]) * (p.lambda[side] + alpha * p.dlambda[side]);
                pairs += 1;
                if soft {
                    total += (p.s[side] + alpha * p.ds[side]) * (p.nu[side] + alpha * p.dnu[side]);
                    pairs += 1;
                }
            }
        }
        if pairs > 0 { total / pairs as f64 } else { 0.0 }
    }

    fn take_step(&mut self, alpha: f64) {
        for (u, du) in self.u.iter_mut().zip(&self.du) {
            *u += alpha * du;
        }
        for (p, soft) in [(&mut self.inputs, false), (&mut self.rows, true)] {
            for side in 0..p.present.len() {
                if !p.present[side] {
                    continue;
                }
                p.t[side] += alpha * p.dt[side];
                p.lambda[side] += alpha * p.dlambda[side];
                if soft {
                    p.s[side] += alpha * p.ds[side];
                    p.nu[side] += alpha * p.dnu[side];
                }
            }
        }
    }
}
