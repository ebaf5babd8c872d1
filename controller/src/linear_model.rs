//! The paper's linearised, discretised prediction model (eq. 1):
//! `xi_{k+1} = xi_0 + T f_c(xi_0, 0) + A (xi_k - xi_0) + B u_k`, `A = I + T df_c/dxi`, `B = T df_c/du`,
//! both evaluated at `(xi_0, u = 0)`.

use nalgebra::{Matrix4, Matrix4x2, Vector2, Vector4};

use crate::model::BicycleModel;

/// Affine model `xi_{k+1} = A xi_k + B u_k + c` around one linearisation state.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteLinearModel {
    pub a: Matrix4<f64>,
    pub b: Matrix4x2<f64>,
    /// Affine term `xi_0 + T f_c(xi_0, 0) - A xi_0`.
    pub c: Vector4<f64>,
}

impl DiscreteLinearModel {
    /// Linearises `model` at `(xi_0, u = 0)` for a sampling time of `dt` seconds.
    pub fn around(model: &BicycleModel, xi0: &Vector4<f64>, dt: f64) -> Self {
        let zero = Vector2::zeros();
        let (jx, ju) = model.jacobians(xi0, &zero);
        let a = Matrix4::identity() + jx * dt;
        let b = ju * dt;
        let c = xi0 + model.derivative(xi0, &zero) * dt - a * xi0;
        Self { a, b, c }
    }

    pub fn step(&self, xi: &Vector4<f64>, u: &Vector2<f64>) -> Vector4<f64> {
        self.a * xi + self.b * u + self.c
    }
}
