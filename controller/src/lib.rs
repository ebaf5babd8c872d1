//! # lanechange-controller
//!
//! The controller half of *Dang et al. 2023, "Incorporating Target Vehicle Trajectories Predicted by Deep
//! Learning Into Model Predictive Controlled Vehicles"*: a kinematic bicycle model, its linearised and
//! discretised prediction model (paper eq. 1), and the MPC of eq. 2
//!
//! ```text
//! min_u  sum_{k=0}^{N-1} ||xi_k - xi_ref||_Q^2 + ||u_k||_R^2  +  ||xi_N - xi_ref||_S^2  + slack penalties
//! s.t.   xi_{k+1} = xi_0 + T f_c(xi_0, 0) + A (xi_k - xi_0) + B u_k        k = 0..N-1
//!        y, psi, v within bounds (soft)                                      k = 1..N
//!        a, delta within bounds (hard)                                       k = 0..N-1
//!        g_k . (x_k, y_k) + s_k >= g_k . p*_k,  s_k >= 0  (safety, eq. 3)   k = 1..N
//! ```
//!
//! solved by one of two backends behind one trait (`qp/`): the condensed backend (states eliminated,
//! warm-started active set verified by the KKT conditions, Mehrotra interior point; the default) or
//! clarabel on a fixed sparsity pattern (the reference, and the stand-in when the condensed backend does
//! not converge). The crate knows nothing about roads, scenarios or environments.

mod config;
mod error;
mod linear_model;
mod model;
mod mpc;
mod qp;
mod safety;
pub mod validation;

pub use config::{
    Bounds, CostWeights, LinearizationMode, MpcConfig, OnsetHedge, PredictionMargin, SafetyConfig, SlackPenalty,
    SolverConfig, MAX_ACCEL_M_S2, MAX_DT_S, MAX_HEDGE_WINDOW_S, MAX_PREDICTION_MARGIN_M_PER_S, MAX_SPEED_M_S,
    PAPER_LATERAL_BOUNDS_M, PAPER_SAMPLING_TIME_S,
};
pub use error::{ConfigError, ControllerError};
pub use linear_model::DiscreteLinearModel;
pub use model::{
    BicycleModel, ControlInput, HeldSteering, VehicleState, INPUT_JACOBIAN_PATTERN, STATE_JACOBIAN_PATTERN,
};
pub use mpc::{
    is_reachable, reachable_rule, Mpc, MpcRequest, MpcSolution, MpcState, MpcStatus, MAX_POSITION_M,
    MAX_STATE_SPEED_M_S,
};
pub use qp::{CondensedSettings, QpBackendKind};
pub use safety::{HalfPlane, SafetyEllipse};

#[cfg(test)]
mod kkt_tests;
