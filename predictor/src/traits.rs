//! The one interface every predictor implements, and what a prediction request carries.

use crate::error::PredictorError;
use crate::lanes::LaneLayout;

/// What the ego vehicle knows about the TV when it asks for a prediction.
#[derive(Debug, Clone, Copy)]
pub struct PredictionRequest<'a> {
    /// Observed TV positions `[x, y]` in metres, `history_dt_s` apart, oldest first; the last one is the
    /// current position.
    pub history: &'a [[f64; 2]],
    /// Spacing of `history`, seconds (0.1 in the paper's data).
    pub history_dt_s: f64,
    /// Current TV heading, radians.
    pub heading: f64,
    /// Current TV speed, metres per second.
    pub speed: f64,
    /// Number of future positions wanted (the MPC horizon `N`).
    pub steps: usize,
    /// Spacing of the wanted positions, seconds (the MPC sampling time `T`).
    pub step_dt_s: f64,
    /// The TV's true positions at those steps, when the simulation can provide them (for [`crate::Oracle`]).
    pub true_future: Option<&'a [[f64; 2]]>,
    /// The road the TV drives on, when known: a road-aware predictor reads where the lanes are (a lane
    /// change ends at a lane centre) and keeps its prediction on the road.
    pub lanes: Option<LaneLayout>,
    /// The requesting (ego) vehicle's current state `[x, y, psi, v]` (metres, metres, radians, metres per
    /// second), when known: an interaction-aware predictor reads the gap and relative speed from it. The
    /// built-in predictors ignore it.
    pub ego_state: Option<[f64; 4]>,
    /// The ego vehicle's recent positions `[x, y]`, spaced and ordered like `history` (empty when unknown).
    pub ego_history: &'a [[f64; 2]],
}

impl<'a> PredictionRequest<'a> {
    /// A request from the TV's history and motion only: no true future, road or ego vehicle (set those
    /// fields when they are known; a road-aware predictor such as the shipped GRU refuses a request
    /// without [`with_lanes`](Self::with_lanes)).
    pub fn new(
        history: &'a [[f64; 2]],
        history_dt_s: f64,
        heading: f64,
        speed: f64,
        steps: usize,
        step_dt_s: f64,
    ) -> Self {
        Self {
            history,
            history_dt_s,
            heading,
            speed,
            steps,
            step_dt_s,
            true_future: None,
            lanes: None,
            ego_state: None,
            ego_history: &[],
        }
    }

    /// This request on the road `lanes`.
    pub fn with_lanes(mut self, lanes: LaneLayout) -> Self {
        self.lanes = Some(lanes);
        self
    }

    /// The current TV position (last history point).
    pub fn current_position(&self) -> Result<[f64; 2], PredictorError> {
        self.history.last().copied().ok_or_else(|| PredictorError::invalid("history", "needs at least one position"))
    }

    /// Rejects non-finite numbers so no predictor has to.
    pub fn validate(&self) -> Result<(), PredictorError> {
        if self.history.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PredictorError::invalid("history", "must be finite"));
        }
        if !self.heading.is_finite() || !self.speed.is_finite() {
            return Err(PredictorError::invalid("heading/speed", "must be finite"));
        }
        if self.ego_state.iter().flatten().chain(self.ego_history.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(PredictorError::invalid("ego_state/ego_history", "must be finite"));
        }
        if let Some(lanes) = self.lanes {
            lanes.validate()?;
        }
        if !(self.step_dt_s > 0.0) || !(self.history_dt_s > 0.0) {
            return Err(PredictorError::invalid("step_dt_s", "time steps must be > 0"));
        }
        self.current_position().map(|_| ())
    }
}

/// A TV trajectory predictor: positions at `step_dt_s, 2 step_dt_s, ..., steps * step_dt_s` ahead.
pub trait TrajectoryPredictor: Send {
    /// Short identifier used in results (`"cv"`, `"oracle"`, `"gru"`).
    fn name(&self) -> &str;

    fn predict(&mut self, request: &PredictionRequest<'_>) -> Result<Vec<[f64; 2]>, PredictorError>;

    /// [`predict`](Self::predict) into `out` (its contents replaced), for callers that keep one buffer
    /// across calls; a predictor whose own work allocates nothing (the GRU) then allocates nothing at all.
    fn predict_into(&mut self, request: &PredictionRequest<'_>, out: &mut Vec<[f64; 2]>) -> Result<(), PredictorError> {
        *out = self.predict(request)?;
        Ok(())
    }

    /// A new episode starts: a predictor that learns from its calls (a filter's estimate, a recurrent
    /// state, statistics) forgets what the last episode taught it, so that an episode's predictions do not
    /// depend on the episodes before it. Called before the episode's first [`predict`](Self::predict), not
    /// when a snapshot is restored: the predictor then continues from the state it has, which is the
    /// original's in a copy made with `clone` (and in a Python environment's copy, which pickles its
    /// predictors), while a Rust snapshot carries none of a predictor's memory. The built-in predictors
    /// keep nothing between calls.
    fn reset(&mut self) -> Result<(), PredictorError> {
        Ok(())
    }

    /// Whether [`PredictionRequest::true_future`] must be filled in (costly for the simulation).
    fn needs_true_future(&self) -> bool {
        false
    }

    fn clone_box(&self) -> Box<dyn TrajectoryPredictor>;
}

impl Clone for Box<dyn TrajectoryPredictor> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}
