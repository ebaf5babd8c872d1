//! The structure-exploiting backend. The states are eliminated ("condensing": `xi_k` is affine in
//! `u_0..u_{k-1}` because the model is linearised once per call), leaving a dense QP in the `2N` inputs
//!
//! ```text
//! min 1/2 u'Hu + f'u + sum_r phi_r(g_r'u + c_r)     s.t.  lb <= u <= ub   (hard input bounds)
//! phi_r(v) = l_r d + q_r d^2,  d = max(0, v - hi_r, lo_r - v)   (soft y/psi/v bounds, safety half-planes)
//! ```
//!
//! which is the QP of [`ClarabelQp`](super::ClarabelQp) with its slacks minimised out (a slack shared by
//! an upper and a lower bound is never positive for both, so one per side gives the same optimum).
//! Each solve runs the dual active-set method ([`dual_active_set`], Goldfarb and Idnani 1983 as in DAQP)
//! from the previous solution's active set shifted by one step ([`WarmStart`]): finite but for degenerate
//! cycles (which the iteration limit ends), its result accepted only once the KKT conditions hold on it
//! ([`kkt_check`]). If it does not end in an accepted optimum within its iteration limit, a Mehrotra
//! (1992) predictor-corrector interior point on the dense problem solves it ([`interior_point`]) and its
//! active set is polished into the exact optimum by the dual method. All buffers are sized at construction; a solve allocates nothing.

mod active_set;
mod dual_active_set;
mod interior_point;
mod kkt_check;

use nalgebra::{Matrix4x2, Vector4};
use serde::{Deserialize, Serialize};

use super::dense::{add_rank_one_lower, dots};
use super::{BackendWarmState, MpcProblem, QpBackend, QpConvergence, QpOutcome, WarmStart, BOUNDED_STATES};
use crate::config::MpcConfig;
use crate::error::ControllerError;
pub(crate) use active_set::ActiveSet as WarmActiveSet;
use active_set::ActiveSet;
use dual_active_set::DualActiveSet;
use interior_point::{InteriorPoint, IpmStatus};

/// Settings of the condensed backend (`MpcConfig.solver.condensed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CondensedSettings {
    /// Relative tolerance of the KKT conditions: primal feasibility per unit of the bound, multiplier
    /// signs per unit of the slack penalty, interior-point residuals. Default 1e-9.
    pub tolerance: f64,
    /// Reuse the previous solution's active set (shifted by one step) as the first guess. Default true.
    pub warm_start: bool,
    /// Iterations of the dual active-set method (each a step towards the working set's minimiser or a
    /// change of the working set) before the interior point takes over (0: the interior point alone, its
    /// result still polished by the dual method). The method ends by itself unless degenerate steps
    /// cycle; the limit bounds the work of such a problem. Default 100 (`lanechange bench` reports the
    /// share of calls that still reach the interior point, docs/benchmarks.md). Also read under its
    /// former name `max_active_set_solves`.
    #[serde(alias = "max_active_set_solves")]
    pub max_dual_iterations: u32,
}

impl Default for CondensedSettings {
    fn default() -> Self {
        Self { tolerance: 1e-9, warm_start: true, max_dual_iterations: 100 }
    }
}

/// The condensed problem's data, rebuilt in place at every call (its safety rows alone at a further SQP
/// pass).
#[derive(Clone, PartialEq)]
pub(super) struct CondensedData {
    /// Number of inputs `n = 2N`.
    pub n: usize,
    /// Hessian `H` (column-major `n x n`, both triangles).
    pub hessian: Vec<f64>,
    /// Linear term `f`.
    pub gradient: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Soft rows `g_r` (row-major, `n` entries each; zero beyond `row_len[r]`).
    pub rows: Vec<f64>,
    pub row_len: Vec<usize>,
    pub row_offset: Vec<f64>,
    /// Soft bounds of `g_r'u + c_r` (infinite where a side is absent).
    pub row_lower: Vec<f64>,
    pub row_upper: Vec<f64>,
    pub penalty_linear: Vec<f64>,
    pub penalty_quadratic: Vec<f64>,
    /// State sensitivities: row `4(k-1) + j` holds `d xi_k[j] / du` (row-major, `n` entries each).
    gamma: Vec<f64>,
    /// Free response `xi_k` for `u = 0`, `k = 1..N`.
    free_response: Vec<Vector4<f64>>,
    /// `A^s B`, `s = 0..N-1`: the blocks of `gamma`.
    markov: Vec<Matrix4x2<f64>>,
    /// What the data other than the safety rows was condensed from (`None`: nothing yet).
    base: Option<BaseKey>,
}

/// Everything the condensed data depends on besides the safety half-planes, for a backend of one config:
/// the SQP passes of one call share it, so only their safety rows are condensed again.
#[derive(Debug, Clone, Copy, PartialEq)]
struct BaseKey {
    xi0: [f64; 4],
    y_ref: f64,
    v_ref: f64,
    previous_input: [f64; 2],
    steer_bound: f64,
}

impl BaseKey {
    /// The key of `problem`. The linear model is a function of `xi0` and the config, so it needs no entry.
    fn of(problem: &MpcProblem<'_>) -> Self {
        Self {
            xi0: problem.xi0.into(),
            y_ref: problem.y_ref,
            v_ref: problem.v_ref,
            previous_input: problem.previous_input,
            steer_bound: problem.steer_bound,
        }
    }
}

impl CondensedData {
    fn new(horizon: usize, with_safety: bool) -> Self {
        let n = 2 * horizon;
        let m = 3 * horizon + if with_safety { horizon } else { 0 };
        Self {
            n,
            hessian: vec![0.0; n * n],
            gradient: vec![0.0; n],
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            rows: vec![0.0; m * n],
            row_len: vec![0; m],
            row_offset: vec![0.0; m],
            row_lower: vec![0.0; m],
            row_upper: vec![0.0; m],
            penalty_linear: vec![0.0; m],
            penalty_quadratic: vec![0.0; m],
            gamma: vec![0.0; 4 * horizon * n],
            free_response: vec![Vector4::zeros(); horizon],
            markov: vec![Matrix4x2::zeros(); horizon],
            base: None,
        }
    }

    pub fn n_rows(&self) -> usize {
        self.row_len.len()
    }

    pub fn row(&self, r: usize) -> &[f64] {
        &self.rows[r * self.n..(r + 1) * self.n]
    }

    /// `out[r] = g_r'u` for every row (its `row_len` entries; [`dots`]: the rows are zero beyond).
    pub fn row_values(&self, u: &[f64], out: &mut [f64]) {
        dots(|r| self.row(r), |r| self.row_len[r], u, out);
    }

    /// The first safety row (after the `3N` state rows); the only rows an SQP pass condenses again.
    pub fn first_safety_row(&self) -> usize {
        3 * self.n / 2
    }

    /// Condenses `problem` into this buffer. The Hessian, gradient, bounds and state rows are kept when
    /// `problem` differs from the one before only in its safety half-planes (an SQP pass of the same call);
    /// the backend's config must be the one it was built for (a new config builds a new backend).
    fn assemble(&mut self, problem: &MpcProblem<'_>) {
        let key = BaseKey::of(problem);
        if self.base != Some(key) {
            self.assemble_base(problem);
            self.base = Some(key);
        }
        self.assemble_safety(problem);
    }

    /// Everything but the safety rows.
    fn assemble_base(&mut self, problem: &MpcProblem<'_>) {
        let horizon = problem.horizon();
        let n = self.n;
        let (a, b, c) = (&problem.model.a, &problem.model.b, &problem.model.c);
        // xi_k = free_response_k + Gamma_k u, where Gamma_k = [A^{k-1} B, ..., A B, B] (the effect of u_t on
        // xi_k is A^{k-1-t} B: the model is linearised once per call, so Gamma is block Toeplitz). The
        // blocks `A^s B` come from `A^s B = A (A^{s-1} B)`, each entry `((p_0 + p_1) + p_2) + p_3` of its
        // products `p_j = A_ij (A^{s-1} B)_j`, and are copied into every step's rows.
        for s in 0..horizon {
            self.markov[s] = if s == 0 {
                *b
            } else {
                let before = &self.markov[s - 1];
                Matrix4x2::from_fn(|i, j| {
                    a[(i, 0)] * before[(0, j)]
                        + a[(i, 1)] * before[(1, j)]
                        + a[(i, 2)] * before[(2, j)]
                        + a[(i, 3)] * before[(3, j)]
                })
            };
        }
        let mut previous = problem.xi0;
        for k in 1..=horizon {
            let current = &mut self.gamma[4 * (k - 1) * n..4 * k * n];
            for (i, out) in current.chunks_exact_mut(n).enumerate() {
                for t in 0..k {
                    let block = &self.markov[k - 1 - t];
                    out[2 * t] = block[(i, 0)];
                    out[2 * t + 1] = block[(i, 1)];
                }
                out[2 * k..].fill(0.0);
            }
            previous = a * previous + c;
            self.free_response[k - 1] = previous;
        }

        let w = &problem.config.weights;
        self.hessian.fill(0.0);
        self.gradient.fill(0.0);
        for k in 0..horizon {
            for i in 0..2 {
                let var = 2 * k + i;
                let rate_terms = if k + 1 < horizon { 2.0 } else { 1.0 };
                self.hessian[var * n + var] += 2.0 * (w.input[i] + rate_terms * w.input_rate[i]);
                if k >= 1 {
                    self.hessian[(var - 2) * n + var] -= 2.0 * w.input_rate[i]; // lower triangle
                }
            }
        }
        for i in 0..2 {
            self.gradient[i] -= 2.0 * w.input_rate[i] * problem.previous_input[i];
        }
        for k in 1..=horizon {
            let weights = problem.state_weights(k);
            let reference = problem.reference(k);
            let len = 2 * k;
            for j in 0..4 {
                if weights[j] == 0.0 {
                    continue;
                }
                let g = &self.gamma[(4 * (k - 1) + j) * n..(4 * (k - 1) + j + 1) * n];
                add_rank_one_lower(&mut self.hessian, n, 2.0 * weights[j], g, len);
                let residual = self.free_response[k - 1][j] - reference[j];
                for col in 0..len {
                    self.gradient[col] += 2.0 * weights[j] * residual * g[col];
                }
            }
        }
        mirror_lower_to_upper(&mut self.hessian, n);

        let (lower, upper) = problem.input_bounds();
        for k in 0..horizon {
            self.lower[2 * k..2 * k + 2].copy_from_slice(&lower);
            self.upper[2 * k..2 * k + 2].copy_from_slice(&upper);
        }

        let limits = problem.state_limits();
        for k in 1..=horizon {
            for (q, &j) in BOUNDED_STATES.iter().enumerate() {
                let r = 3 * (k - 1) + q;
                let source = (4 * (k - 1) + j) * n;
                self.rows[r * n..(r + 1) * n].copy_from_slice(&self.gamma[source..source + n]);
                self.set_row_data(r, 2 * k, self.free_response[k - 1][j], limits[q], problem.state_penalty());
            }
        }
    }

    /// The safety rows: each step's half-plane in the inputs (`Gamma` and the free response are the base's).
    fn assemble_safety(&mut self, problem: &MpcProblem<'_>) {
        let (horizon, n) = (problem.horizon(), self.n);
        if let Some(planes) = problem.safety {
            for k in 1..=horizon {
                let r = 3 * horizon + (k - 1);
                let plane = &planes[k - 1];
                let (gx, gy) = ((4 * (k - 1)) * n, (4 * (k - 1) + 1) * n);
                for col in 0..n {
                    self.rows[r * n + col] =
                        plane.normal[0] * self.gamma[gx + col] + plane.normal[1] * self.gamma[gy + col];
                }
                let free = &self.free_response[k - 1];
                let offset = plane.normal[0] * free[0] + plane.normal[1] * free[1];
                self.set_row_data(r, 2 * k, offset, (plane.offset, f64::INFINITY), problem.safety_penalty());
            }
        }
    }

    fn set_row_data(
        &mut self,
        r: usize,
        len: usize,
        offset: f64,
        (lo, hi): (f64, f64),
        penalty: &crate::config::SlackPenalty,
    ) {
        self.row_len[r] = len;
        self.row_offset[r] = offset;
        self.row_lower[r] = lo;
        self.row_upper[r] = hi;
        self.penalty_linear[r] = penalty.linear;
        self.penalty_quadratic[r] = penalty.quadratic;
    }
}

fn mirror_lower_to_upper(a: &mut [f64], n: usize) {
    for j in 0..n {
        for i in j + 1..n {
            a[i * n + j] = a[j * n + i];
        }
    }
}

/// The condensed backend for one problem shape: data, the two solvers' workspaces and the active set of
/// the last solution (the warm start).
#[derive(Clone)]
pub(crate) struct CondensedQp {
    settings: CondensedSettings,
    max_ipm_iterations: u32,
    data: CondensedData,
    dual: DualActiveSet,
    interior_point: InteriorPoint,
    /// Active set of the last solution (valid only if `has_last_active_set`: not after a failure).
    last_active_set: ActiveSet,
    has_last_active_set: bool,
    guess: ActiveSet,
    /// The last active set of the interior point tried as an exact solve.
    tried: ActiveSet,
    inputs: Vec<[f64; 2]>,
}

impl CondensedQp {
    pub fn new(config: &MpcConfig, with_safety: bool) -> Self {
        let data = CondensedData::new(config.horizon, with_safety);
        let (n, m) = (data.n, data.n_rows());
        Self {
            settings: config.solver.condensed.clone(),
            max_ipm_iterations: config.solver.max_iter,
            dual: DualActiveSet::new(n, m),
            interior_point: InteriorPoint::new(n, m),
            last_active_set: ActiveSet::new(n, m),
            has_last_active_set: false,
            guess: ActiveSet::new(n, m),
            tried: ActiveSet::new(n, m),
            inputs: vec![[0.0; 2]; config.horizon],
            data,
        }
    }
}

/// The interior point's complementarity below which its active set is tried as an exact solve.
const POLISH_BELOW_MU: f64 = 1.0;

impl CondensedQp {
    /// Takes the verified active-set solution (its active set is stored for the next warm start).
    fn accept(&mut self, iterations: u32, interior_point: bool) -> QpOutcome {
        store_inputs(&mut self.inputs, self.dual.solution());
        self.last_active_set.clone_from(&self.guess);
        self.has_last_active_set = true;
        QpOutcome { convergence: QpConvergence::Solved, status: "Solved", iterations, interior_point }
    }

    /// A failed solve (only ever after the interior point ran).
    fn reject(&mut self, status: &'static str, iterations: u32) -> QpOutcome {
        self.has_last_active_set = false;
        QpOutcome { convergence: QpConvergence::Failed, status, iterations, interior_point: true }
    }
}

/// Copies the stacked inputs `u` into per-step pairs.
fn store_inputs(inputs: &mut [[f64; 2]], u: &[f64]) {
    for (k, input) in inputs.iter_mut().enumerate() {
        *input = [u[2 * k], u[2 * k + 1]];
    }
}

impl QpBackend for CondensedQp {
    fn solve(&mut self, problem: &MpcProblem<'_>, warm_start: WarmStart) -> Result<QpOutcome, ControllerError> {
        self.data.assemble(problem);
        let tolerance = self.settings.tolerance;
        let horizon = problem.horizon();
        match (self.has_last_active_set && self.settings.warm_start, warm_start) {
            (true, WarmStart::ShiftedByOneStep) => self.guess.shift_from(&self.last_active_set, horizon),
            (true, WarmStart::SameStep) => self.guess.clone_from(&self.last_active_set),
            _ => self.guess.clear(),
        }
        let mut iterations = 0;
        let limit = self.settings.max_dual_iterations;
        if limit > 0 {
            let (verified, dual_iterations) = self.dual.solve(&self.data, &mut self.guess, limit, tolerance);
            iterations += dual_iterations;
            if verified {
                return Ok(self.accept(iterations, false));
            }
        }
        // Interior point; once the iterate is near the central path's end its active set is tried as
        // an exact solve, which usually ends the iteration early.
        self.interior_point.start(&self.data);
        self.tried.clear();
        for _ in 0..self.max_ipm_iterations {
            let status = self.interior_point.iterate(&self.data, tolerance);
            iterations += 1;
            match status {
                IpmStatus::Running => {}
                IpmStatus::Solved => {
                    self.interior_point.active_set(&self.data, &mut self.guess);
                    let (verified, dual_iterations) =
                        self.dual.solve(&self.data, &mut self.guess, limit.max(1), tolerance);
                    iterations += dual_iterations;
                    // An optimum whose active set does not verify is degenerate; the interior point's
                    // iterate may then be off by more than the tolerance promises, so it is not used.
                    return Ok(if verified {
                        self.accept(iterations, true)
                    } else {
                        self.reject("Unverified", iterations)
                    });
                }
                IpmStatus::NumericalError => return Ok(self.reject("NumericalError", iterations)),
            }
            // Try an exact solve of each new active set the interior point identifies.
            if self.interior_point.mu() < POLISH_BELOW_MU {
                self.interior_point.active_set(&self.data, &mut self.guess);
                if self.guess != self.tried {
                    self.tried.clone_from(&self.guess);
                    let (verified, dual_iterations) = self.dual.solve(&self.data, &mut self.guess, 1, tolerance);
                    iterations += dual_iterations;
                    if verified {
                        return Ok(self.accept(iterations, true));
                    }
                }
            }
        }
        Ok(self.reject("MaxIterations", iterations))
    }

    fn inputs(&self) -> &[[f64; 2]] {
        &self.inputs
    }

    fn try_clone(&self) -> Option<Box<dyn QpBackend>> {
        Some(Box::new(self.clone()))
    }

    fn warm_state(&self) -> Option<BackendWarmState> {
        self.has_last_active_set.then(|| BackendWarmState(self.last_active_set.clone()))
    }

    fn set_warm_state(&mut self, state: Option<&BackendWarmState>) -> Result<(), ControllerError> {
        let Some(BackendWarmState(set)) = state else {
            self.has_last_active_set = false;
            return Ok(());
        };
        let (rows, inputs) = (self.last_active_set.rows.len(), self.last_active_set.inputs.len());
        if set.rows.len() != rows || set.inputs.len() != inputs {
            return Err(ControllerError::invalid_state(
                "warm_state",
                format!(
                    "an active set of {} rows and {} inputs for a problem of {rows} and {inputs}",
                    set.rows.len(),
                    set.inputs.len()
                ),
            ));
        }
        self.last_active_set.clone_from(set);
        self.has_last_active_set = true;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
