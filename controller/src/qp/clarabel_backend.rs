//! The reference backend: the MPC's QP in clarabel's sparse form `min 1/2 z'Pz + q'z  s.t.  Az + s = b,
//! s in K`, solved by clarabel's interior point (Goulart and Chen 2024).
//!
//! Decision vector `z` (sparse, states kept as variables: condensing makes clarabel's KKT system dense):
//! `u_0..u_{N-1}` (2 each), `xi_1..xi_N` (4 each), the safety slacks `s_1..s_N` (only with safety), then the
//! soft-bound slacks `(y, psi, v)` for `k = 1..N`. Rows: `4N` dynamics equalities, then `4N` hard input
//! bounds, `9N` soft state-bound rows and `2N` safety rows (only with safety), all non-negative-cone rows.
//!
//! The sparsity pattern is fixed at construction; every MPC call only rewrites values and then uses
//! clarabel's in-place updates, which require `presolve_enable = false` and keeping structural zeros.

#[cfg(test)]
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT, ZeroConeT,
};
use nalgebra::Vector4;

use super::sparse::{FixedPatternMatrix, PatternBuilder};
use super::{MpcProblem, QpBackend, QpConvergence, QpOutcome, WarmStart, BOUNDED_STATES};
use crate::config::MpcConfig;
use crate::error::ControllerError;
use crate::linear_model::DiscreteLinearModel;
use crate::model::{INPUT_JACOBIAN_PATTERN, STATE_JACOBIAN_PATTERN};
use crate::safety::HalfPlane;

/// Index arithmetic of the decision vector and constraint rows.
#[derive(Debug, Clone, Copy)]
pub(crate) struct QpLayout {
    pub horizon: usize,
    pub with_safety: bool,
    /// Whether `x` is a decision variable. Without safety constraint and with zero `x` weights nothing
    /// depends on `x`, so it is left out (a smaller problem) and recovered from the dynamics afterwards.
    pub with_x: bool,
}

impl QpLayout {
    pub fn new(config: &MpcConfig, with_safety: bool) -> Self {
        let x_weighted = config.weights.state[0] != 0.0 || config.weights.terminal[0] != 0.0;
        Self { horizon: config.horizon, with_safety, with_x: with_safety || x_weighted }
    }
    /// First state component that is a decision variable.
    pub fn first_state(&self) -> usize {
        if self.with_x {
            0
        } else {
            1
        }
    }
    pub fn state_dim(&self) -> usize {
        4 - self.first_state()
    }
    fn n_safety(&self) -> usize {
        if self.with_safety {
            self.horizon
        } else {
            0
        }
    }
    pub fn n_vars(&self) -> usize {
        (2 + self.state_dim() + 3) * self.horizon + self.n_safety()
    }
    pub fn n_rows(&self) -> usize {
        self.n_equalities() + 13 * self.horizon + 2 * self.n_safety()
    }
    pub fn n_equalities(&self) -> usize {
        self.state_dim() * self.horizon
    }
    /// Input `i` of step `k` (`k = 0..N-1`).
    pub fn u(&self, k: usize, i: usize) -> usize {
        2 * k + i
    }
    /// State component `j >= first_state()` of step `k` (`k = 1..N`).
    pub fn xi(&self, k: usize, j: usize) -> usize {
        2 * self.horizon + self.state_dim() * (k - 1) + (j - self.first_state())
    }
    /// Safety slack of step `k` (`k = 1..N`).
    pub fn safety_slack(&self, k: usize) -> usize {
        (2 + self.state_dim()) * self.horizon + (k - 1)
    }
    /// Soft-bound slack of bounded quantity `q` (index into [`BOUNDED_STATES`]) at step `k`.
    pub fn bound_slack(&self, k: usize, q: usize) -> usize {
        (2 + self.state_dim()) * self.horizon + self.n_safety() + 3 * (k - 1) + q
    }
    /// Dynamics row producing component `j` of `xi_{k+1}`.
    pub fn dynamics_row(&self, k: usize, j: usize) -> usize {
        self.state_dim() * k + (j - self.first_state())
    }
    /// Row of `u_{k,i} <= max`.
    pub fn input_upper_row(&self, k: usize, i: usize) -> usize {
        self.n_equalities() + 4 * k + i
    }
    /// Row of `-u_{k,i} <= -min`.
    pub fn input_lower_row(&self, k: usize, i: usize) -> usize {
        self.input_upper_row(k, i) + 2
    }
    /// First of the three rows (upper, lower, slack >= 0) of bounded quantity `q` at step `k`.
    pub fn bound_rows(&self, k: usize, q: usize) -> usize {
        self.n_equalities() + 4 * self.horizon + 9 * (k - 1) + 3 * q
    }
    /// First of the two rows (half-plane, slack >= 0) of the safety constraint at step `k`.
    pub fn safety_rows(&self, k: usize) -> usize {
        self.n_equalities() + 13 * self.horizon + 2 * (k - 1)
    }
}

/// One persistent QP (and its clarabel solver) for a fixed config and safety on/off.
pub(crate) struct ClarabelQp {
    pub layout: QpLayout,
    p: FixedPatternMatrix,
    q: Vec<f64>,
    a: FixedPatternMatrix,
    b: Vec<f64>,
    /// Per step `k = 1..N-1`: `(slot, r, c)` of `-A[r, c]` coupling `xi_k` into the row of `xi_{k+1}`.
    state_coupling_slots: Vec<Vec<(usize, usize, usize)>>,
    /// Per step `k = 0..N-1`: `(slot, r, c)` of `-B[r, c]` coupling `u_k` into the row of `xi_{k+1}`.
    input_coupling_slots: Vec<Vec<(usize, usize, usize)>>,
    /// Per step `k = 1..N`: slots of the half-plane's `x`, `y` coefficients.
    safety_slots: Vec<[usize; 2]>,
    cones: Vec<SupportedConeT<f64>>,
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    /// Inputs of the last solve.
    inputs: Vec<[f64; 2]>,
}

impl ClarabelQp {
    pub fn new(config: &MpcConfig, with_safety: bool) -> Self {
        let layout = QpLayout::new(config, with_safety);
        let n = layout.horizon;
        let (p, q) = build_cost(config, &layout);

        let mut ab = PatternBuilder::new(layout.n_rows(), layout.n_vars());
        let mut b = vec![0.0; layout.n_rows()];
        let mut identity_slots = Vec::with_capacity(4 * n);
        let mut state_coupling_slots = Vec::with_capacity(n.saturating_sub(1));
        let mut input_coupling_slots = Vec::with_capacity(n);
        let first = layout.first_state();
        let diagonal = (first..4).map(|j| (j, j));
        let state_pattern: Vec<(usize, usize)> =
            diagonal.chain(STATE_JACOBIAN_PATTERN).filter(|&(r, c)| r >= first && c >= first).collect();
        let input_pattern: Vec<(usize, usize)> =
            INPUT_JACOBIAN_PATTERN.into_iter().filter(|&(r, _)| r >= first).collect();
        for k in 0..n {
            for j in first..4 {
                identity_slots.push(ab.add(layout.dynamics_row(k, j), layout.xi(k + 1, j)));
            }
            if k >= 1 {
                let slots =
                    state_pattern.iter().map(|&(r, c)| (ab.add(layout.dynamics_row(k, r), layout.xi(k, c)), r, c));
                state_coupling_slots.push(slots.collect());
            }
            let slots = input_pattern.iter().map(|&(r, c)| (ab.add(layout.dynamics_row(k, r), layout.u(k, c)), r, c));
            input_coupling_slots.push(slots.collect());
        }
        let mut input_bound_slots = Vec::with_capacity(4 * n);
        for k in 0..n {
            for i in 0..2 {
                input_bound_slots.push((ab.add(layout.input_upper_row(k, i), layout.u(k, i)), 1.0));
                input_bound_slots.push((ab.add(layout.input_lower_row(k, i), layout.u(k, i)), -1.0));
            }
        }
        let bounds = &config.bounds;
        let limits = [bounds.lateral(), (-bounds.psi_max, bounds.psi_max), (bounds.v_min, bounds.v_max)];
        let mut constant_slots = Vec::with_capacity(7 * n);
        for k in 1..=n {
            for (qi, &j) in BOUNDED_STATES.iter().enumerate() {
                let row = layout.bound_rows(k, qi);
                let s = layout.bound_slack(k, qi);
                constant_slots.push((ab.add(row, layout.xi(k, j)), 1.0));
                constant_slots.push((ab.add(row, s), -1.0));
                constant_slots.push((ab.add(row + 1, layout.xi(k, j)), -1.0));
                constant_slots.push((ab.add(row + 1, s), -1.0));
                constant_slots.push((ab.add(row + 2, s), -1.0));
                b[row] = limits[qi].1;
                b[row + 1] = -limits[qi].0;
            }
        }
        let mut safety_slots = Vec::new();
        if with_safety {
            for k in 1..=n {
                let row = layout.safety_rows(k);
                let s = layout.safety_slack(k);
                safety_slots.push([ab.add(row, layout.xi(k, 0)), ab.add(row, layout.xi(k, 1))]);
                constant_slots.push((ab.add(row, s), -1.0));
                constant_slots.push((ab.add(row + 1, s), -1.0));
            }
        }
        let mut a = ab.finish();
        for slot in identity_slots {
            a.set(slot, 1.0);
        }
        for (slot, v) in input_bound_slots.into_iter().chain(constant_slots) {
            a.set(slot, v);
        }

        let cones = vec![ZeroConeT(layout.n_equalities()), NonnegativeConeT(layout.n_rows() - layout.n_equalities())];
        let s = &config.solver;
        let settings = DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            tol_gap_abs: s.tol_gap_abs,
            tol_gap_rel: s.tol_gap_rel,
            tol_feas: s.tol_feas,
            max_iter: s.max_iter,
            iterative_refinement_enable: s.iterative_refinement,
            equilibrate_enable: s.equilibrate,
            ..DefaultSettings::default()
        };
        Self {
            layout,
            p,
            q,
            a,
            b,
            state_coupling_slots,
            input_coupling_slots,
            safety_slots,
            cones,
            settings,
            solver: None,
            inputs: vec![[0.0; 2]; n],
        }
    }

    /// Writes the dynamics of the model linearised at `xi0` into `A` and `b`.
    fn set_dynamics(&mut self, model: &DiscreteLinearModel, xi0: &Vector4<f64>) {
        let first_rhs = model.a * xi0 + model.c;
        for k in 0..self.layout.horizon {
            let rhs = if k == 0 { &first_rhs } else { &model.c };
            for j in self.layout.first_state()..4 {
                self.b[self.layout.dynamics_row(k, j)] = rhs[j];
            }
            for &(slot, r, c) in &self.input_coupling_slots[k] {
                self.a.set(slot, -model.b[(r, c)]);
            }
        }
        for slots in &self.state_coupling_slots {
            for &(slot, r, c) in slots {
                self.a.set(slot, -model.a[(r, c)]);
            }
        }
    }

    /// Hard input bounds; the steering bound may be tighter than the config's (lateral-acceleration limit).
    fn set_input_bounds(&mut self, (lower, upper): ([f64; 2], [f64; 2])) {
        for k in 0..self.layout.horizon {
            for i in 0..2 {
                self.b[self.layout.input_upper_row(k, i)] = upper[i];
                self.b[self.layout.input_lower_row(k, i)] = -lower[i];
            }
        }
    }

    /// Linear cost terms for the reference `(x_ref(k), y_ref, 0, v_ref)` and the previous applied input.
    fn set_reference(&mut self, problem: &MpcProblem<'_>) {
        for k in 1..=self.layout.horizon {
            let weights = problem.state_weights(k);
            let reference = problem.reference(k);
            for j in self.layout.first_state()..4 {
                self.q[self.layout.xi(k, j)] = -2.0 * weights[j] * reference[j];
            }
        }
        let rate = &problem.config.weights.input_rate;
        for i in 0..2 {
            self.q[self.layout.u(0, i)] = -2.0 * rate[i] * problem.previous_input[i];
        }
    }

    /// Replaces the safety constraint of step `k` (`k = 1..N`) by `plane` (soft, with the step's slack).
    fn set_safety(&mut self, k: usize, plane: &HalfPlane) {
        let [sx, sy] = self.safety_slots[k - 1];
        // g . p + s >= offset  <=>  -g . p - s <= -offset
        self.a.set(sx, -plane.normal[0]);
        self.a.set(sy, -plane.normal[1]);
        self.b[self.layout.safety_rows(k)] = -plane.offset;
    }

    fn run_solver(&mut self) -> Result<(), ControllerError> {
        let solver_error = |e: &dyn std::fmt::Display| ControllerError::Solver(e.to_string());
        match self.solver.as_mut() {
            Some(solver) => {
                solver.update_q(&self.q).map_err(|e| solver_error(&e))?;
                solver.update_A(&self.a.csc.nzval).map_err(|e| solver_error(&e))?;
                solver.update_b(&self.b).map_err(|e| solver_error(&e))?;
            }
            None => {
                let solver =
                    DefaultSolver::new(&self.p.csc, &self.q, &self.a.csc, &self.b, &self.cones, self.settings.clone())
                        .map_err(|e| solver_error(&e))?;
                self.solver = Some(solver);
            }
        }
        self.solver.as_mut().expect("solver was just created").solve();
        Ok(())
    }

    /// Primal solution of the last solve.
    #[cfg(test)]
    pub fn primal(&self) -> &[f64] {
        self.solver.as_ref().map(|s| s.solution.x.as_slice()).unwrap_or(&[])
    }

    /// Problem data `(P upper triangle, q, A, b)`, for independent KKT checks.
    #[cfg(test)]
    pub fn data(&self) -> (&CscMatrix<f64>, &[f64], &CscMatrix<f64>, &[f64]) {
        (&self.p.csc, &self.q, &self.a.csc, &self.b)
    }

    /// Dual `z` and primal slack `s` of the last solve.
    #[cfg(test)]
    pub fn dual(&self) -> (&[f64], &[f64]) {
        self.solver.as_ref().map(|s| (s.solution.z.as_slice(), s.solution.s.as_slice())).unwrap_or((&[], &[]))
    }
}

/// `P` (upper triangle, constant for a config) and the constant part of `q`.
fn build_cost(config: &MpcConfig, layout: &QpLayout) -> (FixedPatternMatrix, Vec<f64>) {
    let n = layout.horizon;
    let w = &config.weights;
    let mut pb = PatternBuilder::new(layout.n_vars(), layout.n_vars());
    let mut values = Vec::new();
    let rate = w.input_rate;
    for k in 0..n {
        for i in 0..2 {
            let var = layout.u(k, i);
            // (u_k - u_{k-1})^2 appears for this k and, unless k is the last step, for k + 1.
            let rate_diagonal = rate[i] * if k + 1 < n { 2.0 } else { 1.0 };
            values.push((pb.add(var, var), 2.0 * (w.input[i] + rate_diagonal)));
            if k >= 1 && rate[i] > 0.0 {
                values.push((pb.add(layout.u(k - 1, i), var), -2.0 * rate[i]));
            }
        }
    }
    for k in 1..=n {
        let weights = if k == n { &w.terminal } else { &w.state };
        for j in layout.first_state()..4 {
            let var = layout.xi(k, j);
            values.push((pb.add(var, var), 2.0 * weights[j]));
        }
    }
    let mut q = vec![0.0; layout.n_vars()];
    let mut slack = |var: usize, penalty: &crate::config::SlackPenalty, q: &mut Vec<f64>| {
        values.push((pb.add(var, var), 2.0 * penalty.quadratic));
        q[var] = penalty.linear;
    };
    if layout.with_safety {
        for k in 1..=n {
            slack(layout.safety_slack(k), &config.safety.slack_penalty, &mut q);
        }
    }
    for k in 1..=n {
        for qi in 0..3 {
            slack(layout.bound_slack(k, qi), &config.state_slack_penalty, &mut q);
        }
    }
    let mut p = pb.finish();
    for (slot, v) in values {
        p.add_to(slot, v);
    }
    (p, q)
}

impl QpBackend for ClarabelQp {
    fn solve(&mut self, problem: &MpcProblem<'_>, _warm_start: WarmStart) -> Result<QpOutcome, ControllerError> {
        self.set_dynamics(problem.model, &problem.xi0);
        self.set_input_bounds(problem.input_bounds());
        self.set_reference(problem);
        if let Some(planes) = problem.safety {
            for (k, plane) in (1..).zip(planes) {
                self.set_safety(k, plane);
            }
        }
        self.run_solver()?;
        let solution = &self.solver.as_ref().expect("run_solver keeps a solver").solution;
        let (status, iterations) = (solution.status, solution.iterations);
        let convergence = match status {
            SolverStatus::Solved => QpConvergence::Solved,
            SolverStatus::AlmostSolved => QpConvergence::AlmostSolved,
            _ => QpConvergence::Failed,
        };
        if convergence != QpConvergence::Failed {
            let (z, layout) = (&solution.x, &self.layout);
            for (k, u) in self.inputs.iter_mut().enumerate() {
                *u = [z[layout.u(k, 0)], z[layout.u(k, 1)]];
            }
        }
        Ok(QpOutcome { convergence, status: status_name(status), iterations, interior_point: false })
    }

    fn inputs(&self) -> &[[f64; 2]] {
        &self.inputs
    }

    /// clarabel's solver cannot be cloned; a fresh one would be equilibrated differently.
    fn try_clone(&self) -> Option<Box<dyn QpBackend>> {
        None
    }
}

/// clarabel's status as a static word (the `Debug` spelling of [`SolverStatus`]).
fn status_name(status: SolverStatus) -> &'static str {
    match status {
        SolverStatus::Unsolved => "Unsolved",
        SolverStatus::Solved => "Solved",
        SolverStatus::PrimalInfeasible => "PrimalInfeasible",
        SolverStatus::DualInfeasible => "DualInfeasible",
        SolverStatus::AlmostSolved => "AlmostSolved",
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
        SolverStatus::MaxIterations => "MaxIterations",
        SolverStatus::MaxTime => "MaxTime",
        SolverStatus::NumericalError => "NumericalError",
        SolverStatus::InsufficientProgress => "InsufficientProgress",
        SolverStatus::CallbackTerminated => "CallbackTerminated",
    }
}
