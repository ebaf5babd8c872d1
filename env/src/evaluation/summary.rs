//! One row of the results table per driver: the episodes' metrics pooled.

use serde::{Deserialize, Serialize};

use super::{mean, nan_as_null, percentile_of_sorted, EpisodeMetrics, PredictionErrorSums, PREDICTION_HORIZONS_S};

/// One row of the results table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriverSummary {
    pub driver: String,
    pub episodes: usize,
    #[serde(with = "nan_as_null")]
    pub collision_rate: f64,
    #[serde(with = "nan_as_null")]
    pub off_road_rate: f64,
    #[serde(with = "nan_as_null")]
    pub mean_min_ellipse_value: f64,
    #[serde(with = "nan_as_null")]
    pub worst_min_ellipse_value: f64,
    #[serde(with = "nan_as_null")]
    pub mean_min_distance_m: f64,
    #[serde(with = "nan_as_null")]
    pub worst_min_distance_m: f64,
    #[serde(with = "nan_as_null")]
    pub mean_speed_m_s: f64,
    #[serde(default, with = "nan_as_null")]
    pub mean_time_lost_s: f64,
    /// Mean over the episodes that recovered.
    #[serde(with = "nan_as_null")]
    pub mean_time_to_recover_s: f64,
    /// Fraction of episodes in which the EV never got back to its reference speed.
    #[serde(with = "nan_as_null")]
    pub not_recovered_rate: f64,
    #[serde(with = "nan_as_null")]
    pub mean_abs_jerk: f64,
    #[serde(with = "nan_as_null")]
    pub mean_abs_steering_rate: f64,
    #[serde(with = "nan_as_null")]
    pub mean_solve_time_us: f64,
    #[serde(with = "nan_as_null")]
    pub p99_solve_time_us: f64,
    /// Fraction of the EV MPC calls in which clarabel stood in for the condensed backend, and fraction
    /// that fell back to a shifted plan or braking.
    #[serde(with = "nan_as_null")]
    pub clarabel_stand_in_rate: f64,
    #[serde(with = "nan_as_null")]
    pub mpc_fallback_rate: f64,
    /// Episodes whose TV cut-in was acceptable when due, and the fraction of them in which the TV
    /// completed it (how often a reactive TV still changes lanes; NaN without such episodes).
    #[serde(default)]
    pub acceptable_cut_ins: usize,
    #[serde(default, with = "nan_as_null")]
    pub cut_in_completion_rate: f64,
    /// Fraction of game-driver steps whose iterated best response converged, and the mean rounds per step
    /// (NaN without a game driver).
    #[serde(default, with = "nan_as_null")]
    pub game_converged_rate: f64,
    #[serde(default, with = "nan_as_null")]
    pub mean_game_rounds: f64,
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_1s_m: f64,
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_2s_m: f64,
    /// Pooled over the episodes; the tables show the RMSE per phase and horizon from it.
    pub prediction_errors: PredictionErrorSums,
}

/// A column of the results table: its name and a row's cell (empty where the value is undefined).
type Column = (&'static str, fn(&DriverSummary) -> String);

/// A number's cell: four decimals, empty where undefined.
fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else {
        String::new()
    }
}

/// The columns of the pooled metrics, in table order; the prediction RMSEs per phase and horizon follow
/// ([`summary_columns`]).
const POOLED_COLUMNS: [Column; 24] = [
    ("driver", |s| s.driver.clone()),
    ("episodes", |s| s.episodes.to_string()),
    ("collision_rate", |s| cell(s.collision_rate)),
    ("off_road_rate", |s| cell(s.off_road_rate)),
    ("mean_min_ellipse_value", |s| cell(s.mean_min_ellipse_value)),
    ("worst_min_ellipse_value", |s| cell(s.worst_min_ellipse_value)),
    ("mean_min_distance_m", |s| cell(s.mean_min_distance_m)),
    ("worst_min_distance_m", |s| cell(s.worst_min_distance_m)),
    ("mean_speed_m_s", |s| cell(s.mean_speed_m_s)),
    ("mean_time_lost_s", |s| cell(s.mean_time_lost_s)),
    ("mean_time_to_recover_s", |s| cell(s.mean_time_to_recover_s)),
    ("not_recovered_rate", |s| cell(s.not_recovered_rate)),
    ("mean_abs_jerk", |s| cell(s.mean_abs_jerk)),
    ("mean_abs_steering_rate", |s| cell(s.mean_abs_steering_rate)),
    ("mean_solve_time_us", |s| cell(s.mean_solve_time_us)),
    ("p99_solve_time_us", |s| cell(s.p99_solve_time_us)),
    ("clarabel_stand_in_rate", |s| cell(s.clarabel_stand_in_rate)),
    ("mpc_fallback_rate", |s| cell(s.mpc_fallback_rate)),
    ("acceptable_cut_ins", |s| s.acceptable_cut_ins.to_string()),
    ("cut_in_completion_rate", |s| cell(s.cut_in_completion_rate)),
    ("game_converged_rate", |s| cell(s.game_converged_rate)),
    ("mean_game_rounds", |s| cell(s.mean_game_rounds)),
    ("prediction_rmse_1s_m", |s| cell(s.prediction_rmse_1s_m)),
    ("prediction_rmse_2s_m", |s| cell(s.prediction_rmse_2s_m)),
];

/// The [`PredictionPhase`](super::PredictionPhase)s' names in the RMSE columns, in declaration order.
const PHASE_NAMES: [&str; 3] = ["before_onset", "after_onset", "steady"];

/// Column names of [`DriverSummary`] in table order: the pooled metrics, then the prediction RMSE per
/// phase and horizon ([`PREDICTION_HORIZONS_S`]), `prediction_rmse_<phase>_<horizon>s_m`.
pub fn summary_columns() -> Vec<String> {
    let pooled = POOLED_COLUMNS.iter().map(|(name, _)| (*name).to_owned());
    pooled.chain(phase_rmse_columns().map(|(name, _, _)| name)).collect()
}

/// `(column name, phase index, horizon index)` of each prediction RMSE per phase and horizon.
fn phase_rmse_columns() -> impl Iterator<Item = (String, usize, usize)> {
    PHASE_NAMES.iter().enumerate().flat_map(|(p, phase)| {
        PREDICTION_HORIZONS_S
            .iter()
            .enumerate()
            .map(move |(h, horizon)| (format!("prediction_rmse_{phase}_{horizon}s_m"), p, h))
    })
}

impl DriverSummary {
    pub fn from_episodes(driver: &str, episodes: &[EpisodeMetrics]) -> Self {
        // Of no episodes every rate is undefined (NaN), not 0.
        let n = episodes.len() as f64;
        let fraction = |f: fn(&EpisodeMetrics) -> bool| episodes.iter().filter(|e| f(e)).count() as f64 / n;
        let worst = |f: fn(&EpisodeMetrics) -> f64| episodes.iter().map(f).fold(f64::INFINITY, f64::min);
        let mut times: Vec<f64> = episodes.iter().flat_map(|e| e.solve_times_us.iter().copied()).collect();
        times.sort_by(f64::total_cmp);
        let p99 = percentile_of_sorted(&times, 0.99);
        let finite_mean = |f: fn(&EpisodeMetrics) -> f64| mean(episodes.iter().map(f).filter(|v| v.is_finite()));
        let per_call = |count: u32| if times.is_empty() { f64::NAN } else { count as f64 / times.len() as f64 };
        let acceptable: Vec<&EpisodeMetrics> = episodes.iter().filter(|e| e.tv_cut_in_acceptable).collect();
        let game_sum = |f: fn(&EpisodeMetrics) -> u32| episodes.iter().map(f).sum::<u32>();
        let ratio = |a: u32, b: u32| if b == 0 { f64::NAN } else { a as f64 / b as f64 };
        let mut prediction_errors = PredictionErrorSums::default();
        for e in episodes {
            prediction_errors.add(&e.prediction_errors);
        }
        Self {
            driver: driver.to_string(),
            episodes: episodes.len(),
            collision_rate: fraction(|e| e.collision),
            off_road_rate: fraction(|e| e.off_road),
            mean_min_ellipse_value: mean(episodes.iter().map(|e| e.min_ellipse_value)),
            worst_min_ellipse_value: worst(|e| e.min_ellipse_value),
            mean_min_distance_m: mean(episodes.iter().map(|e| e.min_distance_m)),
            worst_min_distance_m: worst(|e| e.min_distance_m),
            mean_speed_m_s: mean(episodes.iter().map(|e| e.mean_speed_m_s)),
            mean_time_lost_s: finite_mean(|e| e.time_lost_s),
            mean_time_to_recover_s: finite_mean(|e| e.time_to_recover_s),
            not_recovered_rate: fraction(|e| e.time_to_recover_s.is_nan()),
            mean_abs_jerk: finite_mean(|e| e.mean_abs_jerk),
            mean_abs_steering_rate: finite_mean(|e| e.mean_abs_steering_rate),
            mean_solve_time_us: mean(times.iter().copied()),
            p99_solve_time_us: p99,
            clarabel_stand_in_rate: per_call(episodes.iter().map(|e| e.clarabel_stand_ins).sum()),
            mpc_fallback_rate: per_call(episodes.iter().map(|e| e.mpc_fallbacks).sum()),
            acceptable_cut_ins: acceptable.len(),
            cut_in_completion_rate: ratio(
                acceptable.iter().filter(|e| e.tv_cut_in_completed).count() as u32,
                acceptable.len() as u32,
            ),
            game_converged_rate: ratio(game_sum(|e| e.game_converged_steps), game_sum(|e| e.game_steps)),
            mean_game_rounds: ratio(game_sum(|e| e.game_rounds), game_sum(|e| e.game_steps)),
            prediction_rmse_1s_m: prediction_errors.pooled_rmse(1),
            prediction_rmse_2s_m: prediction_errors.pooled_rmse(2),
            prediction_errors,
        }
    }

    /// The row's cells in [`summary_columns`] order.
    pub(crate) fn values(&self) -> Vec<String> {
        let pooled = POOLED_COLUMNS.iter().map(|(_, value)| value(self));
        pooled.chain(self.prediction_rmse_by_phase().map(|(_, rmse)| cell(rmse))).collect()
    }

    /// The prediction RMSE per phase and horizon as `(column name, metres)` (NaN without predictions in
    /// that phase), as the tables show it: what a caller of the serialised summary, which holds only the
    /// sums, would otherwise compute again.
    pub fn prediction_rmse_by_phase(&self) -> impl Iterator<Item = (String, f64)> + '_ {
        phase_rmse_columns().map(|(name, p, h)| (name, self.prediction_errors.rmse(p, h)))
    }
}
