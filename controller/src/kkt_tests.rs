//! Optimality of the MPC's QP checked outside the backends: a dense reference assembly of `P, q, A, b`
//! written here from the equations (compared entry by entry with clarabel's sparse data), the KKT
//! conditions of clarabel's solution against that reference, and a brute-force active-set enumeration of
//! small condensed instances (condensed here independently of the condensed backend) that both backends
//! must match.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::qp::{ClarabelQp, MpcProblem, QpBackend, WarmStart};
use crate::{DiscreteLinearModel, Mpc, MpcConfig, MpcRequest, QpBackendKind, SolverConfig, VehicleState};

/// One MPC call's data: the paper MPC's QP with constant-speed linearisation points.
struct Fixture {
    config: MpcConfig,
    model: DiscreteLinearModel,
    xi0: nalgebra::Vector4<f64>,
    y_ref: f64,
    v_ref: f64,
    previous_input: [f64; 2],
    planes: Vec<crate::HalfPlane>,
}

impl Fixture {
    fn new(config: &MpcConfig, state: VehicleState, y_ref: f64, v_ref: f64, tv: &[[f64; 2]]) -> Self {
        let xi0 = state.to_vector();
        let model = DiscreteLinearModel::around(&config.vehicle, &xi0, config.sampling_time_s());
        let planes = (1..=config.horizon)
            .map(|k| {
                let d = k as f64 * config.sampling_time_s() * state.v;
                let point = [state.x + d * state.psi.cos(), state.y + d * state.psi.sin()];
                config.safety.ellipse.tangent_half_plane(point, tv[k - 1])
            })
            .collect();
        Self { config: config.clone(), model, xi0, y_ref, v_ref, previous_input: [0.4, -0.05], planes }
    }

    fn problem(&self) -> MpcProblem<'_> {
        MpcProblem {
            config: &self.config,
            model: &self.model,
            xi0: self.xi0,
            y_ref: self.y_ref,
            v_ref: self.v_ref,
            previous_input: self.previous_input,
            steer_bound: self.config.bounds.steer_max,
            safety: Some(&self.planes),
        }
    }

    fn solve_with_clarabel(&self) -> ClarabelQp {
        let mut qp = ClarabelQp::new(&self.config, true);
        let outcome = qp.solve(&self.problem(), WarmStart::Cold).unwrap();
        assert_eq!(outcome.status, "Solved");
        qp
    }

    /// `(P (full), q, A, b)` of `min 1/2 z'Pz + q'z s.t. Az + s = b`, written densely from the MPC's
    /// equations in the variable and row order of [`QpLayout`](crate::qp::QpLayout).
    fn reference(&self, qp: &ClarabelQp) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>) {
        let l = &qp.layout;
        let (n, c) = (l.horizon, &self.config);
        let w = &c.weights;
        let (mut p, mut q) = (DMatrix::zeros(l.n_vars(), l.n_vars()), DVector::zeros(l.n_vars()));
        let (mut a, mut b) = (DMatrix::zeros(l.n_rows(), l.n_vars()), DVector::zeros(l.n_rows()));
        // Cost: sum_k ||u_k||_R^2 + ||u_k - u_{k-1}||_W^2 (u_{-1} = previous input).
        for k in 0..n {
            for i in 0..2 {
                let u = l.u(k, i);
                p[(u, u)] += 2.0 * w.input[i] + 2.0 * w.input_rate[i];
                if k == 0 {
                    q[u] -= 2.0 * w.input_rate[i] * self.previous_input[i];
                } else {
                    let before = l.u(k - 1, i);
                    p[(before, before)] += 2.0 * w.input_rate[i];
                    p[(u, before)] -= 2.0 * w.input_rate[i];
                    p[(before, u)] -= 2.0 * w.input_rate[i];
                }
            }
        }
        // States: ||xi_k - ref_k||^2 with Q (k < N) or S (k = N); ref_k = (x0 + k T v_ref, y_ref, 0, v_ref).
        for k in 1..=n {
            let weights = if k == n { w.terminal } else { w.state };
            let reference = [self.xi0[0] + k as f64 * c.sampling_time_s() * self.v_ref, self.y_ref, 0.0, self.v_ref];
            for j in l.first_state()..4 {
                p[(l.xi(k, j), l.xi(k, j))] += 2.0 * weights[j];
                q[l.xi(k, j)] -= 2.0 * weights[j] * reference[j];
            }
        }
        // Dynamics xi_{k+1} - A xi_k - B u_k = c (k = 0: A xi_0 moves to the right-hand side).
        for k in 0..n {
            for j in l.first_state()..4 {
                let row = l.dynamics_row(k, j);
                a[(row, l.xi(k + 1, j))] = 1.0;
                for col in 0..2 {
                    a[(row, l.u(k, col))] = -self.model.b[(j, col)];
                }
                b[row] = self.model.c[j];
                for col in 0..4 {
                    if k == 0 {
                        b[row] += self.model.a[(j, col)] * self.xi0[col];
                    } else if col >= l.first_state() {
                        a[(row, l.xi(k, col))] = -self.model.a[(j, col)];
                    }
                }
            }
        }
        // Hard input bounds.
        let bounds = [(c.bounds.accel_min, c.bounds.accel_max), (-c.bounds.steer_max, c.bounds.steer_max)];
        for k in 0..n {
            for (i, (lo, hi)) in bounds.into_iter().enumerate() {
                a[(l.input_upper_row(k, i), l.u(k, i))] = 1.0;
                b[l.input_upper_row(k, i)] = hi;
                a[(l.input_lower_row(k, i), l.u(k, i))] = -1.0;
                b[l.input_lower_row(k, i)] = -lo;
            }
        }
        // Soft y, psi, v bounds: xi - s <= hi, -xi - s <= -lo, -s <= 0; penalty l s + q s^2.
        let limits = [c.bounds.lateral(), (-c.bounds.psi_max, c.bounds.psi_max), (c.bounds.v_min, c.bounds.v_max)];
        for k in 1..=n {
            for (quantity, (lo, hi)) in limits.into_iter().enumerate() {
                let (row, slack, state) =
                    (l.bound_rows(k, quantity), l.bound_slack(k, quantity), l.xi(k, quantity + 1));
                a[(row, state)] = 1.0;
                a[(row, slack)] = -1.0;
                b[row] = hi;
                a[(row + 1, state)] = -1.0;
                a[(row + 1, slack)] = -1.0;
                b[row + 1] = -lo;
                a[(row + 2, slack)] = -1.0;
                p[(slack, slack)] += 2.0 * c.state_slack_penalty.quadratic;
                q[slack] += c.state_slack_penalty.linear;
            }
        }
        // Safety: g . (x, y) + s >= offset, s >= 0.
        for k in 1..=n {
            let (row, slack, plane) = (l.safety_rows(k), l.safety_slack(k), &self.planes[k - 1]);
            a[(row, l.xi(k, 0))] = -plane.normal[0];
            a[(row, l.xi(k, 1))] = -plane.normal[1];
            a[(row, slack)] = -1.0;
            b[row] = -plane.offset;
            a[(row + 1, slack)] = -1.0;
            p[(slack, slack)] += 2.0 * c.safety.slack_penalty.quadratic;
            q[slack] += c.safety.slack_penalty.linear;
        }
        (p, q, a, b)
    }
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
/// Max violation of primal feasibility, dual feasibility, stationarity and complementarity of clarabel's
/// primal-dual solution, measured on the reference problem of `fixture` (not on clarabel's own data).
fn kkt_violation(fixture: &Fixture, qp: &ClarabelQp) -> [f64; 4] {
    let (p, q, a, b) = fixture.reference(qp);
    let x = DVector::from_column_slice(qp.primal());
    let (z, _) = qp.dual();
    let z = DVector::from_column_slice(z);
    let n_eq = qp.layout.n_equalities();

    let slack = &b - &a * &x; // must be 0 on equality rows, >= 0 on inequality rows
    let primal =
        slack.iter().enumerate().map(|(i, &s)| if i < n_eq { s.abs() } else { (-s).max(0.0) }).fold(0.0, f64::max);
    let dual = z.iter().skip(n_eq).map(|&zi| (-zi).max(0.0)).fold(0.0, f64::max);
    let stationarity = (&p * &x + &q + a.transpose() * &z).amax();
    let complementarity = slack.iter().zip(z.iter()).skip(n_eq).map(|(s, zi)| (s * zi).abs()).fold(0.0, f64::max);
    [primal, dual, stationarity, complementarity]
}

#[test]
fn clarabel_data_equals_the_dense_reference_assembly_entry_by_entry() {
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, 2.625 + 0.5 * k as f64]).collect();
    for config in [tight_config(10), MpcConfig { solver: SolverConfig::tight(), ..MpcConfig::comfort() }] {
        let fixture = Fixture::new(&config, VehicleState::new(28.0, 6.0, 0.08, 21.0), 7.875, 20.0, &tv);
        let qp = fixture.solve_with_clarabel();
        let (p, q, a, b) = fixture.reference(&qp);
        let (p_upper, q_qp, a_qp, b_qp) = qp.data();
        let p_upper = dense(p_upper);
        let p_qp = &p_upper + p_upper.transpose() - DMatrix::from_diagonal(&p_upper.diagonal());
        assert!(
            p_upper.lower_triangle() == DMatrix::from_diagonal(&p_upper.diagonal()),
            "clarabel gets the upper triangle"
        );
        for (name, ours, theirs) in [("P", &p, &p_qp), ("A", &a, &dense(a_qp))] {
            assert_eq!(ours.shape(), theirs.shape(), "{name}");
            for (index, (x, y)) in ours.iter().zip(theirs.iter()).enumerate() {
                assert!((x - y).abs() <= 1e-12 * (1.0 + x.abs()), "{name} entry {index}: reference {x} vs {y}");
            }
        }
        for (name, ours, theirs) in [("q", &q, q_qp), ("b", &b, b_qp)] {
            for (i, (x, y)) in ours.iter().zip(theirs.iter()).enumerate() {
                assert!((x - y).abs() <= 1e-12 * (1.0 + x.abs()), "{name}[{i}]: reference {x} vs {y}");
            }
        }
    }
}

#[test]
fn qp_optimum_satisfies_kkt_conditions_with_active_safety_constraint() {
    let config = tight_config(10);
    let ev = VehicleState::new(28.0, 7.875, 0.0, 20.0);
    // TV merging right in front of the EV: the safety constraint is active.
    let tv: Vec<[f64; 2]> = (1..=10).map(|k| [36.0 + 3.6 * k as f64, 2.625 + 0.5 * k as f64]).collect();
    let mut fixture = Fixture::new(&config, ev, 7.875, 20.0, &tv);
    fixture.previous_input = [0.0; 2];
    let qp = fixture.solve_with_clarabel();
    let sol =
        Mpc::new(config.clone()).unwrap().solve(&MpcRequest::new(ev, 7.875, 20.0).with_tv_positions(&tv)).unwrap();
    let [primal, dual, stationarity, complementarity] = kkt_violation(&fixture, &qp);
    assert!(primal < 1e-7, "primal infeasibility {primal}");
    assert!(dual < 1e-9, "dual infeasibility {dual}");
    assert!(stationarity < 1e-5, "stationarity residual {stationarity}");
    assert!(complementarity < 1e-6, "complementarity {complementarity}");
    // The constraint is really active (otherwise this test would not exercise it): the EV brakes.
    // The safety constraint must really bind at some step, or this test would not exercise it.
    let ellipse = config.safety.ellipse;
    let tightest = (1..=10)
        .map(|k| {
            ellipse.tangent_half_plane(sol.linearization_points[k - 1], tv[k - 1]).margin(sol.states[k].position())
        })
        .fold(f64::INFINITY, f64::min);
    assert!(tightest.abs() < 1e-6, "no active safety constraint (smallest margin {tightest})");
}

#[test]
fn qp_optimum_satisfies_kkt_conditions_on_random_instances() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..20 {
        let ev = VehicleState::new(
            0.0,
            rng.random_range(2.0..13.0),
            rng.random_range(-0.3..0.3),
            rng.random_range(5.0..35.0),
        );
        let tv: Vec<[f64; 2]> =
            (1..=10).map(|k| [rng.random_range(-5.0..30.0) + k as f64, rng.random_range(1.0..14.0)]).collect();
        let fixture =
            Fixture::new(&tight_config(10), ev, rng.random_range(2.0..13.0), rng.random_range(10.0..30.0), &tv);
        let v = kkt_violation(&fixture, &fixture.solve_with_clarabel());
        assert!(v[0] < 1e-6 && v[1] < 1e-9 && v[2] < 1e-4 && v[3] < 1e-5, "KKT violation {v:?} for {ev:?}");
    }
}

/// Condensed cost `1/2 u'Hu + f'u` over the inputs of the no-safety MPC (states eliminated).
fn condensed_problem(
    config: &MpcConfig,
    state: VehicleState,
    y_ref: f64,
    v_ref: f64,
) -> (DMatrix<f64>, DVector<f64>, DMatrix<f64>, DVector<f64>) {
    let n = config.horizon;
    let lin = DiscreteLinearModel::around(&config.vehicle, &state.to_vector(), config.sampling_time_s());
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
        let reference =
            DVector::from_column_slice(&[state.x + k as f64 * config.sampling_time_s() * v_ref, y_ref, 0.0, v_ref]);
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
            let rhs = DVector::from_fn(free.len(), |r, _| {
                -(f[free[r]] + (0..n).filter(|j| fixed[*j].is_some()).map(|j| h[(free[r], j)] * u[j]).sum::<f64>())
            });
            let Some(sol) = hff.cholesky().map(|ch| ch.solve(&rhs)) else { continue };
            for (r, &i) in free.iter().enumerate() {
                u[i] = sol[r];
            }
        }
        if (0..n).any(|i| u[i] < lo[i] - 1e-12 || u[i] > hi[i] + 1e-12) {
            continue;
        }
        let cost = 0.5 * u.dot(&(h * &u)) + f.dot(&u);
        if best.as_ref().is_none_or(|(b, _)| cost < *b) {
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
        let state = VehicleState::new(
            0.0,
            rng.random_range(4.0..11.0),
            rng.random_range(-0.2..0.2),
            rng.random_range(8.0..30.0),
        );
        let y_ref = rng.random_range(2.0..13.5);
        let v_ref = rng.random_range(5.0..35.0);
        let (h, f, rows, offset) = condensed_problem(&config, state, y_ref, v_ref);
        let b = &config.bounds;
        let lo: Vec<f64> = (0..6).map(|i| if i % 2 == 0 { b.accel_min } else { -b.steer_max }).collect();
        let hi: Vec<f64> = (0..6).map(|i| if i % 2 == 0 { b.accel_max } else { b.steer_max }).collect();
        let u_exact = brute_force_box_qp(&h, &f, &lo, &hi);
        let states = &rows * &u_exact + &offset;
        let inside = (0..3).all(|k| {
            states[3 * k] > b.lateral().0
                && states[3 * k] < b.lateral().1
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
