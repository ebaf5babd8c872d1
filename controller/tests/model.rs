//! The bicycle model against independent computations: finite differences and RK4's convergence order.

use controller::{BicycleModel, DiscreteLinearModel, INPUT_JACOBIAN_PATTERN, STATE_JACOBIAN_PATTERN};
use nalgebra::{Vector2, Vector4};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_point(rng: &mut ChaCha8Rng) -> (Vector4<f64>, Vector2<f64>) {
    let s = Vector4::new(
        rng.random_range(-50.0..50.0),
        rng.random_range(0.0..15.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(0.0..40.0),
    );
    let u = Vector2::new(rng.random_range(-9.0..6.0), rng.random_range(-0.5..0.5));
    (s, u)
}

#[test]
fn jacobians_match_central_finite_differences() {
    let model = BicycleModel { l_front: 1.2, l_rear: 1.7 };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let h = 1e-6;
    for _ in 0..200 {
        let (s, u) = random_point(&mut rng);
        let (ja, jb) = model.jacobians(&s, &u);
        for c in 0..4 {
            let mut e = Vector4::zeros();
            e[c] = h;
            let fd = (model.derivative(&(s + e), &u) - model.derivative(&(s - e), &u)) / (2.0 * h);
            for r in 0..4 {
                assert!(
                    (fd[r] - ja[(r, c)]).abs() < 1e-6 * (1.0 + fd[r].abs()),
                    "dA[{r},{c}] fd {} vs {}",
                    fd[r],
                    ja[(r, c)]
                );
            }
        }
        for c in 0..2 {
            let mut e = Vector2::zeros();
            e[c] = h;
            let fd = (model.derivative(&s, &(u + e)) - model.derivative(&s, &(u - e))) / (2.0 * h);
            for r in 0..4 {
                assert!(
                    (fd[r] - jb[(r, c)]).abs() < 1e-6 * (1.0 + fd[r].abs()),
                    "dB[{r},{c}] fd {} vs {}",
                    fd[r],
                    jb[(r, c)]
                );
            }
        }
    }
}

#[test]
fn jacobian_entries_outside_the_declared_patterns_are_zero() {
    let model = BicycleModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for _ in 0..100 {
        let (s, u) = random_point(&mut rng);
        let (ja, jb) = model.jacobians(&s, &u);
        for r in 0..4 {
            for c in 0..4 {
                if !STATE_JACOBIAN_PATTERN.contains(&(r, c)) {
                    assert_eq!(ja[(r, c)], 0.0, "A[{r},{c}]");
                }
            }
            for c in 0..2 {
                if !INPUT_JACOBIAN_PATTERN.contains(&(r, c)) {
                    assert_eq!(jb[(r, c)], 0.0, "B[{r},{c}]");
                }
            }
        }
    }
}

#[test]
fn rk4_converges_with_fourth_order() {
    let model = BicycleModel::default();
    let s0 = Vector4::new(0.0, 2.0, 0.1, 15.0);
    let u = Vector2::new(1.5, 0.3);
    let integrate = |steps: usize| {
        let dt = 1.0 / steps as f64;
        (0..steps).fold(s0, |s, _| model.rk4_step(&s, &u, dt))
    };
    let reference = integrate(4096);
    let err = |steps| (integrate(steps) - reference).norm();
    let (e1, e2, e3) = (err(8), err(16), err(32));
    let order1 = (e1 / e2).log2();
    let order2 = (e2 / e3).log2();
    assert!((3.7..4.3).contains(&order1), "observed order {order1} (errors {e1:e}, {e2:e})");
    assert!((3.7..4.3).contains(&order2), "observed order {order2} (errors {e2:e}, {e3:e})");
}

#[test]
fn rk4_steps_under_a_held_steering_are_the_textbook_stages_bit_for_bit() {
    // The integrator evaluates the slip angle once per held steering; its stages must be the kinematic
    // bicycle's equations at each stage's state, written out here, with the same rounding.
    let model = BicycleModel::default();
    let f = |s: &Vector4<f64>, u: &Vector2<f64>| {
        let beta = (model.l_rear / (model.l_front + model.l_rear) * u[1].tan()).atan();
        Vector4::new(s[3] * (s[2] + beta).cos(), s[3] * (s[2] + beta).sin(), s[3] / model.l_rear * beta.sin(), u[0])
    };
    let bits = |v: Vector4<f64>| v.map(f64::to_bits);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let (s, u) = random_point(&mut rng);
        let dt = rng.random_range(0.001..0.2);
        let k1 = f(&s, &u);
        let k2 = f(&(s + k1 * (dt / 2.0)), &u);
        let k3 = f(&(s + k2 * (dt / 2.0)), &u);
        let k4 = f(&(s + k3 * dt), &u);
        let textbook = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        assert_eq!(bits(model.rk4_step(&s, &u, dt)), bits(textbook));
        assert_eq!(bits(model.rk4_step_held(&s, u[0], &model.held_steering(u[1]), dt)), bits(textbook));
    }
}

#[test]
fn straight_driving_without_input_is_exact() {
    let model = BicycleModel::default();
    let s = model.rk4_step(&Vector4::new(1.0, 2.0, 0.0, 20.0), &Vector2::zeros(), 0.2);
    assert_eq!(s, Vector4::new(5.0, 2.0, 0.0, 20.0));
}

#[test]
fn linear_model_matches_the_paper_form_and_first_order_taylor() {
    let model = BicycleModel::default();
    let xi0 = Vector4::new(10.0, 5.0, 0.2, 18.0);
    let dt = 0.2;
    let lin = DiscreteLinearModel::around(&model, &xi0, dt);
    // xi_1 = xi_0 + T f(xi_0, 0) + B u when xi_k = xi_0.
    let u = Vector2::new(0.5, 0.01);
    let expected = xi0 + model.derivative(&xi0, &Vector2::zeros()) * dt + lin.b * u;
    assert!((lin.step(&xi0, &u) - expected).norm() < 1e-12);
    // For a small perturbation the linear step is close to the Euler step of the nonlinear model.
    let xi = xi0 + Vector4::new(0.1, -0.05, 0.01, 0.2);
    let euler = xi + model.derivative(&xi, &u) * dt;
    assert!((lin.step(&xi, &u) - euler).norm() < 1e-3);
}
