//! The conventional constant-velocity prediction the paper argues against.

use crate::error::PredictorError;
use crate::traits::{PredictionRequest, TrajectoryPredictor};

/// The conventional prediction: the TV keeps its current speed and heading,
/// `(x + k T v cos psi, y + k T v sin psi)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstantVelocity;

impl TrajectoryPredictor for ConstantVelocity {
    fn name(&self) -> &str {
        "cv"
    }

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        request.validate()?;
        let [x, y] = request.current_position()?;
        let (sin, cos) = request.heading.sin_cos();
        Ok((1..=request.steps)
            .map(|k| {
                let d = k as f64 * request.step_dt_s * request.speed;
                [x + d * cos, y + d * sin]
            })
            .collect())
    }

    fn clone_box(&self) -> Box<dyn TrajectoryPredictor> {
        Box::new(*self)
    }
}
