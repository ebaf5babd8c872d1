//! Optimality of the MPC's QP checked outside the backends: the KKT conditions of clarabel's solution
//! computed from its problem data, and a brute-force active-set enumeration of small condensed instances
//! (condensed here independently of the condensed backend) that both backends must match.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::qp::{ClarabelQp, MpcProblem, QpBackend, WarmStart};
use crate::{DiscreteLinearModel, Mpc, MpcConfig, MpcRequest, QpBackendKind, SolverConfig, VehicleState};

/// Solves the paper MPC's QP (constant-speed linearisation points) with clarabel directly.
fn clarabel_solve(config: &MpcConfig, state: VehicleState, y_ref: f64, v_ref: f64, tv: &[[f64; 2]]) -> ClarabelQp {
    let xi0 = state.to_vector();
    let model = DiscreteLinearModel::around(&config.vehicle, &xi0, config.dt);
    let planes: Vec<_> = (1..=config.horizon)
        .map(|k| {
            let d = k as f64 * config.dt * state.v;
            let point = [state.x + d * state.psi.cos(), state.y + d * state.psi.sin()];
            config.safety.ellipse.tangent_half_plane(point, tv[k - 1])
        })
        .collect();
    let problem = MpcProblem {
        config,
        model: &model,
        xi0,
        y_ref,
        v_ref,
        previous_input: [0.0; 2],
        steer_bound: config.bounds.steer_max,
        safety: Some(&planes),
    };
    let mut qp = ClarabelQp::new(config, true);
    let outcome = qp.solve(&problem, WarmStart::Cold).unwrap();
    assert_eq!(outcome.status, "Solved");
    qp
}

fn tight_config(horizon: usize) -> MpcConfig {
    MpcConfig { horizon, solver: SolverConfig::tight(), ..MpcConfig::default() }
}

fn dense(m: &clarabel::algebra::CscMatrix<f64>) -> DMatrix<f64> {
    let mut d = DMatrix::zeros(m.m, m.n);
    for c in 0..m.n {
        for nz in m.colptr[c]..m.colptr[c + 1] {
            d[(m.rowval[nz], c)] += m.nzval[nz];
        }
    }
    d
}

/// Max violation of primal feasibility, dual feasibility, stationarity and complementarity.
fn kkt_violation(qp: &ClarabelQp) -> [f64; 4] {
    let (p_upper, q, a, b) = qp.data();
    let p_upper = dense(p_upper);
    let p = &p_upper + p_upper.transpose() - DMatrix::from_diagonal(&p_upper.diagonal());
    let a = dense(a);
    let x = DVector::from_column_slice(qp.primal());
    let (z, _) = qp.dual();
    let z = DVector::from_column_slice(z);
    let q = DVector::from_column_slice(q);
    let b = DVector::from_column_slice(b);
    let n_eq = qp.layout.n_equalities();

    let slack = &b - &a * &x; // must be 0 on equality rows, >= 0 on inequality rows
    let primal = slack.iter().enumerate().map(|(i, &s)| if i < n_eq { s.abs() } else { (-s).max(0.0) }).fold(0.0, f64::max);
    let dual = z.iter().skip(n_eq).map(|&zi| (-zi).max(0.0)).fold(0.0, f64::max);
    let stationarity = (&p * &x + &q + a.transpose() * &z).amax();
    let complementarity = slack.iter().zip(z.iter()).skip(n_eq).map(|(s, zi)| (s * zi).abs()).fold(0.0, f64::max);
    [primal, dual, stationarity, complementarity]
}

#[test]
fn qp_optimum_satisfies_kkt_conditions_with_active_safety_constraint() {
    let config = tight_config(10);
    let ev = VehicleState::new(28.0, 7.875, 0.0, 20.0);
    // TV merging right in front of the EV: the safety constraint is active.
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, 2.625 + 0.5 * k as f64]).collect();
    let qp = clarabel_solve(&config, ev, 7.875, 20.0, &tv);
    let sol = Mpc::new(config.clone()).unwrap().solve(&MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
    let [primal, dual, stationarity, complementarity] = kkt_violation(&qp);
    assert!(primal < 1e-7, "primal infeasibility {primal}");
    assert!(dual < 1e-9, "dual infeasibility {dual}");
    assert!(stationarity < 1e-5, "stationarity residual {stationarity}");
    assert!(complementarity < 1e-6, "complementarity {complementarity}");
    // The constraint is really active (otherwise this test would not exercise it): the EV brakes.
    // The safety constraint must really bind at some step, or this test would not exercise it.
    let ellipse = config.safety.ellipse;
    let tightest = (1..=10)
        .map(|k| ellipse.tangent_half_plane(sol.linearization_points[k - 1], tv[k - 1]).margin(sol.states[k].position()))
        .fold(f64::INFINITY, f64::min);
    assert!(tightest.abs() < 1e-6, "no active safety constraint (smallest margin {tightest})");
}

#[test]
fn qp_optimum_satisfies_kkt_conditions_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        let ev = VehicleState::new(0.0, rng.random_range(2.0..13.0), rng.random_range(-0.3..0.3), rng.random_range(5.0..35.0));
        let tv: Vec<[f64; 2]> = (1..=10)
            .map(|k| [rng.random_range(-5.0..30.0) + k as f64, rng.random_range(1.0..14.0)])
            .collect();
        let qp = clarabel_solve(&tight_config(10), ev, rng.random_range(2.0..13.0), rng.random_range(10.0..30.0), &tv);
        let v = kkt_violation(&qp);
        assert!(v[0] < 1e-6 && v[1] < 1e-9 && v[2] < 1e-4 && v[3] < 1e-5, "KKT violation {v:?} for {ev:?}");
    }
}

/// Condensed cost `1/2 u'Hu + f'u` over the inputs of the no-safety MPC (states eliminated).
fn condensed_problem(config: &MpcConfig, state: VehicleState, y_ref: f64, v_ref: f64) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>) {
    let n = config.horizon;
    let lin = DiscreteLinearModel::around(&config.vehicle, &state.to_vector(), config.dt);
    // xi_k = G_k u + h_k
    let mut g = vec![DMatrix::<f64>::zeros(4, 2 * n)];
    let mut h = vec![DVector::from_column_slice(state.to_vector().as_slice())];
    let a = DMatrix::from_column_slice(4, 4, lin.a.as_slice());
    let bm = DMatrix::from_column_slice(4, 2, lin.b.as_slice());
    let c = DVector::from_column_slice(lin.c.as_slice());
    for k in 0..n {
        let mut gk = &a * &g[k];
        gk.view_mut((0, 2 * k), (4, 2)).copy_from(&bm);
        let hk = &a * &h[k] + &c;
        g.push(gk);
        h.push(hk);
    }
    let mut hess = DMatrix::<f64>::zeros(2 * n, 2 * n);
    let mut lin_term = DVector::<f64>::zeros(2 * n);
    for k in 1..=n {
        let w = if k == n { config.weights.terminal } else { config.weights.state };
        let reference = DVector::from_column_slice(&[state.x + k as f64 * config.dt * v_ref, y_ref, 0.0, v_ref]);
        let wq = DMatrix::from_diagonal(&DVector::from_column_slice(&w));
        hess += 2.0 * g[k].transpose() * &wq * &g[k];
        lin_term += 2.0 * g[k].transpose() * &wq * (&h[k] - reference);
    }
    for k in 0..n {
        for i in 0..2 {
            hess[(2 * k + i, 2 * k + i)] += 2.0 * config.weights.input[i];
        }
    }
    // Rows of the soft-bounded states (y, psi, v) for k = 1..N, to check they stay inside their bounds.
    let mut bounded = DMatrix::zeros(3 * n, 2 * n);
    let mut offset = DVector::zeros(3 * n);
    for k in 1..=n {
        for (qi, j) in [1usize, 2, 3].into_iter().enumerate() {
            bounded.row_mut(3 * (k - 1) + qi).copy_from(&g[k].row(j));
            offset[3 * (k - 1) + qi] = h[k][j];
        }
    }
    (hess, lin_term, bounded, offset)
}

/// Exact minimiser of a box-constrained QP by enumerating every active set (3^n of them).
fn brute_force_box_qp(h: &DMatrix<f64>, f: &DVector<f64>, lo: &[f64], hi: &[f64]) -> DVector<f64> {
    let n = f.len();
    let mut best: Option<(f64, DVector<f64>)> = None;
    for code in 0..3usize.pow(n as u32) {
        let mut c = code;
        let mut fixed = vec![None; n];
        for item in fixed.iter_mut().enumerate() {
            let (i, slot) = item;
            *slot = match c % 3 {
                0 => None,
                1 => Some(lo[i]),
                _ => Some(hi[i]),
            };
            c /= 3;
        }
        let free: Vec<usize> = (0..n).filter(|&i| fixed[i].is_none()).collect();
        let mut u = DVector::from_iterator(n, fixed.iter().map(|v| v.unwrap_or(0.0)));
        if !free.is_empty() {
            let hff = DMatrix::from_fn(free.len(), free.len(), |r, c| h[(free[r], free[c])]);
            let rhs = DVector::from_fn(free.len(), |r, _| -(f[free[r]] + (0..n).filter(|j| fixed[*j].is_some()).map(|j| h[(free[r], j)] * u[j]).sum::<f64>()));
            let Some(sol) = hff.cholesky().map(|ch| ch.solve(&rhs)) else { continue };
            for (r, &i) in free.iter().enumerate() {
                u[i] = sol[r];
            }
        }
        if (0..n).any(|i| u[i] < lo[i] - 1e-12 || u[i] > hi[i] + 1e-12) {
            continue;
        }
        let cost = 0.5 * u.dot(&(h * &u)) + f.dot(&u);
        if best.as_ref().map_or(true, |(b, _)| cost < *b) {
            best = Some((cost, u));
        }
    }
    best.expect("the box is non-empty").1
}

#[test]
fn qp_matches_brute_force_active_set_enumeration_on_small_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut saturated_instances = 0;
    let mut checked = 0;
    while checked < 12 {
        let config = tight_config(3);
        let state = VehicleState::new(0.0, rng.random_range(4.0..11.0), rng.random_range(-0.2..0.2), rng.random_range(8.0..30.0));
        let y_ref = rng.random_range(2.0..13.5);
        let v_ref = rng.random_range(5.0..35.0);
        let (h, f, rows, offset) = condensed_problem(&config, state, y_ref, v_ref);
        let b = &config.bounds;
        let lo: Vec<f64> = (0..6).map(|i| if i % 2 == 0 { b.accel_min } else { -b.steer_max }).collect();
        let hi: Vec<f64> = (0..6).map(|i| if i % 2 == 0 { b.accel_max } else { b.steer_max }).collect();
        let u_exact = brute_force_box_qp(&h, &f, &lo, &hi);
        let states = &rows * &u_exact + &offset;
        let inside = (0..3).all(|k| {
            states[3 * k] > b.y_min
                && states[3 * k] < b.y_max
                && states[3 * k + 1].abs() < b.psi_max
                && states[3 * k + 2] > b.v_min
                && states[3 * k + 2] < b.v_max
        });
        if !inside {
            continue; // a soft bound would be active: the box QP is not the same problem
        }
        checked += 1;
        if u_exact.iter().zip(lo.iter().zip(&hi)).any(|(u, (l, h))| (u - l).abs() < 1e-9 || (u - h).abs() < 1e-9) {
            saturated_instances += 1;
        }
        for backend in [QpBackendKind::Clarabel, QpBackendKind::Condensed] {
            let mut config = config.clone();
            config.solver.backend = backend;
            let sol = Mpc::new(config).unwrap().solve(&MpcRequest::new(state, y_ref, v_ref)).unwrap();
            for k in 0..3 {
                let (a, d) = (sol.inputs[k].accel, sol.inputs[k].steer);
                assert!((a - u_exact[2 * k]).abs() < 1e-6, "{backend:?} accel[{k}] {a} vs {}", u_exact[2 * k]);
                assert!((d - u_exact[2 * k + 1]).abs() < 1e-6, "{backend:?} steer[{k}] {d} vs {}", u_exact[2 * k + 1]);
            }
        }
    }
    assert!(saturated_instances >= 3, "too few instances with active input bounds: {saturated_instances}");
}
