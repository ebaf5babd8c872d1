//! The oracle predictor: the TV's true future, the upper bound for evaluation.

use crate::error::PredictorError;
use crate::traits::{PredictionRequest, TrajectoryPredictor};

/// Returns the TV's true future, supplied by the simulation: the best any predictor can do.
#[derive(Debug, Clone, Copy, Default)]
pub struct Oracle;

impl TrajectoryPredictor for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError> {
        request.validate()?;
        let future = request.true_future.ok_or_else(|| {
            PredictorError::invalid(
                "true_future",
                "the oracle needs the TV's true future (a TV driven by a driver, not by external actions)",
            )
        })?;
        if future.len() < request.steps {
            return Err(PredictorError::invalid(
                "true_future",
                format!("needs {} positions, got {}", request.steps, future.len()),
            ));
        }
        Ok(future[..request.steps].to_vec())
    }

    fn needs_true_future(&self) -> bool {
        true
    }

    fn clone_box(&self) -> Box<dyn TrajectoryPredictor> {
        Box::new(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ConstantVelocity;

    fn request<'a>(history: &'a [[f64; 2]], future: Option<&'a [[f64; 2]]>) -> PredictionRequest<'a> {
        PredictionRequest { true_future: future, ..PredictionRequest::new(history, 0.1, 0.0, 10.0, 2, 0.2) }
    }

    #[test]
    fn oracle_returns_the_true_future_and_refuses_without_it() {
        let future = [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]];
        let h = [[0.0, 0.0]];
        assert_eq!(Oracle.predict(&request(&h, Some(&future))).unwrap(), vec![[1.0, 2.0], [3.0, 4.0]]);
        let err = Oracle.predict(&request(&h, None)).unwrap_err();
        assert!(err.to_string().contains("true_future"));
    }

    #[test]
    fn constant_velocity_extrapolates_heading_and_speed() {
        let h = [[-1.0, 0.0], [0.0, 1.0]];
        let mut r = request(&h, None);
        r.heading = std::f64::consts::FRAC_PI_2;
        let p = ConstantVelocity.predict(&r).unwrap();
        assert!((p[0][0] - 0.0).abs() < 1e-12 && (p[0][1] - 3.0).abs() < 1e-12);
        assert!((p[1][1] - 5.0).abs() < 1e-12);
    }

    #[test]
    fn predictors_reject_non_finite_history() {
        let h = [[f64::NAN, 0.0]];
        assert!(ConstantVelocity.predict(&request(&h, None)).is_err());
        assert!(ConstantVelocity.predict(&request(&[], None)).is_err());
    }
}
