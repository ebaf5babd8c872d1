//! Kinematic bicycle model (Kong et al. 2015, centre-of-gravity reference).
//!
//! The same model drives the plant (integrated with RK4) and, linearised, the MPC's prediction model, so
//! the controller and the simulation agree on what a state and an input mean.

use nalgebra::{Matrix4, Matrix4x2, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Vehicle state `xi = (x, y, psi, v)` in the road frame (x along the road, y to the left).
///
/// Serialised as the array `[x, y, psi, v]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 4]", into = "[f64; 4]")]
pub struct VehicleState {
    /// Longitudinal position of the centre of gravity, metres.
    pub x: f64,
    /// Lateral position of the centre of gravity, metres (0 = right road edge).
    pub y: f64,
    /// Heading relative to the road direction, radians (positive = turning left).
    pub psi: f64,
    /// Speed, metres per second.
    pub v: f64,
}

impl VehicleState {
    pub const fn new(x: f64, y: f64, psi: f64, v: f64) -> Self {
        Self { x, y, psi, v }
    }

    pub fn to_vector(self) -> Vector4<f64> {
        Vector4::new(self.x, self.y, self.psi, self.v)
    }

    pub fn from_vector(v: &Vector4<f64>) -> Self {
        Self::new(v[0], v[1], v[2], v[3])
    }

    /// Position `(x, y)` in metres.
    pub fn position(&self) -> [f64; 2] {
        [self.x, self.y]
    }

    /// Position after `t_s` seconds (negative: before) at the current speed and heading, metres: the
    /// constant-speed assumption of the linearisation points and of the pre-episode histories.
    pub fn constant_speed_position(&self, t_s: f64) -> [f64; 2] {
        let (sin, cos) = self.psi.sin_cos();
        let d = t_s * self.v;
        [self.x + d * cos, self.y + d * sin]
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.psi.is_finite() && self.v.is_finite()
    }
}

impl From<[f64; 4]> for VehicleState {
    fn from(a: [f64; 4]) -> Self {
        Self::new(a[0], a[1], a[2], a[3])
    }
}

impl From<VehicleState> for [f64; 4] {
    fn from(s: VehicleState) -> Self {
        [s.x, s.y, s.psi, s.v]
    }
}

/// Control input `u = (a, delta)`. Serialised as the array `[a, delta]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
pub struct ControlInput {
    /// Longitudinal acceleration, metres per second squared.
    pub accel: f64,
    /// Front-wheel steering angle, radians (positive = left).
    pub steer: f64,
}

impl ControlInput {
    pub const ZERO: Self = Self { accel: 0.0, steer: 0.0 };

    pub const fn new(accel: f64, steer: f64) -> Self {
        Self { accel, steer }
    }

    pub fn to_vector(self) -> Vector2<f64> {
        Vector2::new(self.accel, self.steer)
    }

    pub fn is_finite(&self) -> bool {
        self.accel.is_finite() && self.steer.is_finite()
    }
}

impl From<[f64; 2]> for ControlInput {
    fn from(a: [f64; 2]) -> Self {
        Self::new(a[0], a[1])
    }
}

impl From<ControlInput> for [f64; 2] {
    fn from(u: ControlInput) -> Self {
        [u.accel, u.steer]
    }
}

/// Geometry of the kinematic bicycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BicycleModel {
    /// Distance from the centre of gravity to the front axle, metres. Paper default: 1.5.
    pub l_front: f64,
    /// Distance from the centre of gravity to the rear axle, metres. Paper default: 1.5.
    pub l_rear: f64,
}

impl Default for BicycleModel {
    fn default() -> Self {
        Self { l_front: 1.5, l_rear: 1.5 }
    }
}

impl BicycleModel {
    pub fn validate(&self) -> Result<(), ConfigError> {
        crate::validation::require_positive("vehicle.l_front", self.l_front)?;
        crate::validation::require_positive("vehicle.l_rear", self.l_rear)
    }

    /// Wheelbase `l_f + l_r`, metres.
    pub fn wheelbase(&self) -> f64 {
        self.l_front + self.l_rear
    }

    fn rear_ratio(&self) -> f64 {
        self.l_rear / self.wheelbase()
    }

    /// Slip angle `beta` of the centre of gravity for a steering angle, radians.
    pub fn slip_angle(&self, steer: f64) -> f64 {
        (self.rear_ratio() * steer.tan()).atan()
    }

    /// Continuous dynamics `f_c(xi, u)`.
    pub fn derivative(&self, s: &Vector4<f64>, u: &Vector2<f64>) -> Vector4<f64> {
        self.derivative_held(s, u[0], &self.held_steering(u[1]))
    }

    /// What every evaluation of `f_c` under one steering angle shares: its slip angle and that angle's sine.
    pub fn held_steering(&self, steer: f64) -> HeldSteering {
        let beta = self.slip_angle(steer);
        HeldSteering { beta, sin_beta: beta.sin() }
    }

    /// `f_c(xi, u)` for `u = (accel, steering)`.
    #[inline(always)]
    fn derivative_held(&self, s: &Vector4<f64>, accel: f64, steering: &HeldSteering) -> Vector4<f64> {
        let (psi, v) = (s[2], s[3]);
        let HeldSteering { beta, sin_beta } = *steering;
        Vector4::new(v * (psi + beta).cos(), v * (psi + beta).sin(), v / self.l_rear * sin_beta, accel)
    }

    /// Analytic Jacobians `(df_c/dxi, df_c/du)` at `(xi, u)`.
    ///
    /// Only the entries listed in [`STATE_JACOBIAN_PATTERN`] and [`INPUT_JACOBIAN_PATTERN`] can be nonzero;
    /// the QP stores exactly those so its sparsity pattern never changes between MPC calls.
    pub fn jacobians(&self, s: &Vector4<f64>, u: &Vector2<f64>) -> (Matrix4<f64>, Matrix4x2<f64>) {
        let (psi, v) = (s[2], s[3]);
        let beta = self.slip_angle(u[1]);
        let heading = psi + beta;
        let (sin_h, cos_h) = heading.sin_cos();
        let ratio = self.rear_ratio();
        let tan_d = u[1].tan();
        // d beta / d delta = ratio * sec^2(delta) / (1 + ratio^2 tan^2(delta)).
        let dbeta = ratio * (1.0 + tan_d * tan_d) / (1.0 + ratio * ratio * tan_d * tan_d);

        let mut a = Matrix4::zeros();
        a[(0, 2)] = -v * sin_h;
        a[(0, 3)] = cos_h;
        a[(1, 2)] = v * cos_h;
        a[(1, 3)] = sin_h;
        a[(2, 3)] = beta.sin() / self.l_rear;

        let mut b = Matrix4x2::zeros();
        b[(0, 1)] = -v * sin_h * dbeta;
        b[(1, 1)] = v * cos_h * dbeta;
        b[(2, 1)] = v / self.l_rear * beta.cos() * dbeta;
        b[(3, 0)] = 1.0;
        (a, b)
    }

    /// One classical Runge-Kutta step of length `dt` seconds with the input held constant.
    pub fn rk4_step(&self, s: &Vector4<f64>, u: &Vector2<f64>, dt: f64) -> Vector4<f64> {
        self.rk4_step_held(s, u[0], &self.held_steering(u[1]), dt)
    }

    /// [`rk4_step`](Self::rk4_step) under a steering angle's [`held_steering`](Self::held_steering): the
    /// integrator's substeps of one control period hold the steering, so its `tan`, `atan` and `sin` are
    /// evaluated once per period rather than in each of the substeps' four stages. The values are the
    /// same, bit for bit.
    pub fn rk4_step_held(&self, s: &Vector4<f64>, accel: f64, steering: &HeldSteering, dt: f64) -> Vector4<f64> {
        let k1 = self.derivative_held(s, accel, steering);
        let k2 = self.derivative_held(&(s + k1 * (dt / 2.0)), accel, steering);
        let k3 = self.derivative_held(&(s + k2 * (dt / 2.0)), accel, steering);
        let k4 = self.derivative_held(&(s + k3 * dt), accel, steering);
        s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
    }
}

/// The slip angle `beta` (rad) of a steering angle and `sin(beta)` ([`BicycleModel::held_steering`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldSteering {
    beta: f64,
    sin_beta: f64,
}

/// `(row, col)` entries of `df_c/dxi` that can be nonzero.
pub const STATE_JACOBIAN_PATTERN: [(usize, usize); 5] = [(0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
/// `(row, col)` entries of `df_c/du` that can be nonzero.
pub const INPUT_JACOBIAN_PATTERN: [(usize, usize); 4] = [(0, 1), (1, 1), (2, 1), (3, 0)];
