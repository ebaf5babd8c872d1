//! Evaluation metrics of episodes and their summary per driver (the baseline study): safety, speed,
//! comfort, solve times and the EV predictor's accuracy. Shared by the CLI, the Python evaluation and
//! the stable-baselines3 comparison, so every driver is measured the same way.

use serde::{Deserialize, Serialize};

use crate::trajectory::Trajectory;

/// JSON has no NaN: undefined metrics are written as `null` and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Within this of the reference speed the EV counts as recovered, metres per second.
pub const RECOVERY_TOLERANCE_M_S: f64 = 0.5;

/// Horizons at which the EV driver's TV predictions are scored, seconds ahead.
pub const PREDICTION_HORIZONS_S: [f64; 3] = [0.5, 1.0, 2.0];

/// When a prediction is made, relative to the TV's manoeuvre: where a predictor wins or loses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum PredictionPhase {
    /// A lane change is planned but the TV has not moved yet: no history shows it (at or before the
    /// control step at which the TV's reference switches).
    BeforeOnset,
    /// Within the first second after that step: the manoeuvre's first instants.
    FirstSecondAfterOnset,
    /// Everything else: lane keeping, settling, the rest of the episode.
    Steady,
}

impl PredictionPhase {
    /// The phase of a prediction made at `t_s` when the TV's manoeuvre begins (its reference switches)
    /// at `onset_s` (`None`: the TV keeps its lane), seconds.
    pub fn at(t_s: f64, onset_s: Option<f64>) -> Self {
        const EPS: f64 = 1e-9;
        match onset_s {
            Some(onset) if t_s <= onset + EPS => Self::BeforeOnset,
            Some(onset) if t_s <= onset + 1.0 + EPS => Self::FirstSecondAfterOnset,
            _ => Self::Steady,
        }
    }
}

/// The position `ahead` control periods on (fractional: linear between the periods' points `point(j)`).
fn interpolate(point: impl Fn(usize) -> Option<[f64; 2]>, ahead: f64) -> Option<[f64; 2]> {
    let i = (ahead + 1e-9).floor() as usize;
    let frac = ahead - i as f64;
    let a = point(i)?;
    if frac <= 1e-9 {
        return Some(a);
    }
    let b = point(i + 1)?;
    Some([a[0] + frac * (b[0] - a[0]), a[1] + frac * (b[1] - a[1])])
}

/// Squared prediction errors (both coordinates, metres squared) and their count, per
/// [`PredictionPhase`] (rows, in declaration order) and horizon ([`PREDICTION_HORIZONS_S`], columns): summed
/// so that RMSEs pool over episodes exactly.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictionErrorSums {
    pub squared_error_m2: [[f64; 3]; 3],
    pub count: [[usize; 3]; 3],
}

impl PredictionErrorSums {
    /// Element-wise RMSE of `phase` at horizon index `h`, metres (NaN without predictions).
    pub fn rmse(&self, phase: usize, h: usize) -> f64 {
        let n = self.count[phase][h];
        if n == 0 {
            f64::NAN
        } else {
            (self.squared_error_m2[phase][h] / n as f64).sqrt()
        }
    }

    /// Element-wise RMSE over every phase at horizon index `h`, metres.
    pub fn pooled_rmse(&self, h: usize) -> f64 {
        let n: usize = (0..3).map(|p| self.count[p][h]).sum();
        if n == 0 {
            f64::NAN
        } else {
            ((0..3).map(|p| self.squared_error_m2[p][h]).sum::<f64>() / n as f64).sqrt()
        }
    }

    fn add(&mut self, other: &Self) {
        for p in 0..3 {
            for h in 0..3 {
                self.squared_error_m2[p][h] += other.squared_error_m2[p][h];
                self.count[p][h] += other.count[p][h];
            }
        }
    }

    /// Of a trajectory's EV predictions against the TV's true states.
    fn of(t: &Trajectory) -> Self {
        let task = &t.scenario.tv_task;
        let onset_s = (task.target_lane != task.lane)
            .then(|| crate::scenario::first_control_step_at_or_after(task.lane_change_start_s, t.dt));
        let mut sums = Self::default();
        for (k, prediction) in t.tv_predictions.iter().enumerate() {
            let phase = PredictionPhase::at(k as f64 * t.dt, onset_s) as usize;
            let predicted = |j: usize| match j {
                0 => t.tv_states.get(k).map(|s| [s.x, s.y]),
                _ => prediction.get(j - 1).copied(),
            };
            let truth = |j: usize| t.tv_states.get(k + j).map(|s| [s.x, s.y]);
            for (h, seconds) in PREDICTION_HORIZONS_S.iter().enumerate() {
                let ahead = seconds / t.dt;
                let (Some(p), Some(q)) = (interpolate(predicted, ahead), interpolate(truth, ahead)) else { continue };
                sums.squared_error_m2[phase][h] += (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                sums.count[phase][h] += 2;
            }
        }
        sums
    }
}

/// Metrics of one episode (EV = the evaluated vehicle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub steps: usize,
    pub collision: bool,
    pub off_road: bool,
    #[serde(with = "nan_as_null")]
    pub min_ellipse_value: f64,
    /// Metres.
    #[serde(with = "nan_as_null")]
    pub min_distance_m: f64,
    /// Mean EV speed over the states, metres per second.
    #[serde(with = "nan_as_null")]
    pub mean_speed_m_s: f64,
    /// Time from the EV's slowest moment until it is back within 0.5 m/s of its reference speed, seconds;
    /// 0 if it never fell below that, NaN if it never recovered.
    #[serde(with = "nan_as_null")]
    pub time_to_recover_s: f64,
    /// Mean |da/dt| over consecutive control periods, metres per second cubed.
    #[serde(with = "nan_as_null")]
    pub mean_abs_jerk: f64,
    /// Mean |d delta/dt|, radians per second.
    #[serde(with = "nan_as_null")]
    pub mean_abs_steering_rate: f64,
    /// EV MPC solve times of every step, microseconds (empty for non-MPC drivers).
    pub solve_times_us: Vec<f64>,
    /// EV MPC calls in which clarabel stood in for the configured QP backend, and calls that fell back
    /// to a shifted plan or braking.
    #[serde(default)]
    pub clarabel_stand_ins: u32,
    #[serde(default)]
    pub mpc_fallbacks: u32,
    /// Element-wise RMSE of the EV driver's TV prediction at 1 s and 2 s ahead, metres (NaN without one).
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_1s_m: f64,
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_2s_m: f64,
    /// The same errors per phase of the TV's manoeuvre and horizon, for pooling over episodes.
    #[serde(default)]
    pub prediction_errors: PredictionErrorSums,
}

fn mean(v: impl IntoIterator<Item = f64>) -> f64 {
    let (s, n) = v.into_iter().fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

impl EpisodeMetrics {
    pub fn from_trajectory(t: &Trajectory) -> Self {
        let dt = t.dt;
        let speeds: Vec<f64> = t.ev_states.iter().map(|s| s.v).collect();
        let v_ref = t.scenario.ev_task.reference_speed;
        let (i_min, v_min) =
            speeds.iter().copied().enumerate().fold((0, f64::INFINITY), |a, (i, v)| if v < a.1 { (i, v) } else { a });
        let time_to_recover_s = if v_min >= v_ref - RECOVERY_TOLERANCE_M_S {
            0.0
        } else {
            speeds[i_min..]
                .iter()
                .position(|&v| v >= v_ref - RECOVERY_TOLERANCE_M_S)
                .map_or(f64::NAN, |k| k as f64 * dt)
        };
        let rate = |f: fn(&controller::ControlInput) -> f64| {
            mean(t.ev_inputs.windows(2).map(|w| (f(&w[1]) - f(&w[0])).abs() / dt))
        };
        let prediction_errors = PredictionErrorSums::of(t);
        Self {
            steps: t.len(),
            collision: t.collision,
            off_road: t.off_road,
            min_ellipse_value: t.min_ellipse_value,
            min_distance_m: t.min_rectangle_distance,
            mean_speed_m_s: mean(speeds.iter().copied()),
            time_to_recover_s,
            mean_abs_jerk: rate(|u| u.accel),
            mean_abs_steering_rate: rate(|u| u.steer),
            solve_times_us: t.ev_mpc.iter().flatten().map(|m| m.solve_time_us).collect(),
            clarabel_stand_ins: t.ev_mpc.iter().flatten().filter(|m| m.clarabel_fallbacks > 0).count() as u32,
            mpc_fallbacks: t.ev_mpc.iter().flatten().filter(|m| m.status.is_fallback()).count() as u32,
            prediction_rmse_1s_m: prediction_errors.pooled_rmse(1),
            prediction_rmse_2s_m: prediction_errors.pooled_rmse(2),
            prediction_errors,
        }
    }
}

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
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_1s_m: f64,
    #[serde(with = "nan_as_null")]
    pub prediction_rmse_2s_m: f64,
    /// Pooled over the episodes; the tables show the RMSE per phase and horizon from it.
    pub prediction_errors: PredictionErrorSums,
}

/// Column names of [`DriverSummary`] in table order: the prediction RMSEs per [`PredictionPhase`] and
/// horizon last (`prediction_rmse_<phase>_<horizon>_m`).
pub const SUMMARY_COLUMNS: [&str; 28] = [
    "driver",
    "episodes",
    "collision_rate",
    "off_road_rate",
    "mean_min_ellipse_value",
    "worst_min_ellipse_value",
    "mean_min_distance_m",
    "worst_min_distance_m",
    "mean_speed_m_s",
    "mean_time_to_recover_s",
    "not_recovered_rate",
    "mean_abs_jerk",
    "mean_abs_steering_rate",
    "mean_solve_time_us",
    "p99_solve_time_us",
    "clarabel_stand_in_rate",
    "mpc_fallback_rate",
    "prediction_rmse_1s_m",
    "prediction_rmse_2s_m",
    "prediction_rmse_before_onset_0.5s_m",
    "prediction_rmse_before_onset_1s_m",
    "prediction_rmse_before_onset_2s_m",
    "prediction_rmse_after_onset_0.5s_m",
    "prediction_rmse_after_onset_1s_m",
    "prediction_rmse_after_onset_2s_m",
    "prediction_rmse_steady_0.5s_m",
    "prediction_rmse_steady_1s_m",
    "prediction_rmse_steady_2s_m",
];

impl DriverSummary {
    pub fn from_episodes(driver: &str, episodes: &[EpisodeMetrics]) -> Self {
        let n = episodes.len().max(1) as f64;
        let fraction = |f: fn(&EpisodeMetrics) -> bool| episodes.iter().filter(|e| f(e)).count() as f64 / n;
        let worst = |f: fn(&EpisodeMetrics) -> f64| episodes.iter().map(f).fold(f64::INFINITY, f64::min);
        let mut times: Vec<f64> = episodes.iter().flat_map(|e| e.solve_times_us.iter().copied()).collect();
        times.sort_by(f64::total_cmp);
        let p99 = if times.is_empty() {
            f64::NAN
        } else {
            times[((times.len() as f64 * 0.99).ceil() as usize).clamp(1, times.len()) - 1]
        };
        let finite_mean = |f: fn(&EpisodeMetrics) -> f64| mean(episodes.iter().map(f).filter(|v| v.is_finite()));
        let per_call = |count: u32| if times.is_empty() { f64::NAN } else { count as f64 / times.len() as f64 };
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
            mean_time_to_recover_s: finite_mean(|e| e.time_to_recover_s),
            not_recovered_rate: fraction(|e| e.time_to_recover_s.is_nan()),
            mean_abs_jerk: finite_mean(|e| e.mean_abs_jerk),
            mean_abs_steering_rate: finite_mean(|e| e.mean_abs_steering_rate),
            mean_solve_time_us: mean(times.iter().copied()),
            p99_solve_time_us: p99,
            clarabel_stand_in_rate: per_call(episodes.iter().map(|e| e.clarabel_stand_ins).sum()),
            mpc_fallback_rate: per_call(episodes.iter().map(|e| e.mpc_fallbacks).sum()),
            prediction_rmse_1s_m: prediction_errors.pooled_rmse(1),
            prediction_rmse_2s_m: prediction_errors.pooled_rmse(2),
            prediction_errors,
        }
    }

    fn values(&self) -> [String; 28] {
        let f = |v: f64| if v.is_finite() { format!("{v:.4}") } else { String::new() };
        let e = &self.prediction_errors;
        [
            self.driver.clone(),
            self.episodes.to_string(),
            f(self.collision_rate),
            f(self.off_road_rate),
            f(self.mean_min_ellipse_value),
            f(self.worst_min_ellipse_value),
            f(self.mean_min_distance_m),
            f(self.worst_min_distance_m),
            f(self.mean_speed_m_s),
            f(self.mean_time_to_recover_s),
            f(self.not_recovered_rate),
            f(self.mean_abs_jerk),
            f(self.mean_abs_steering_rate),
            f(self.mean_solve_time_us),
            f(self.p99_solve_time_us),
            f(self.clarabel_stand_in_rate),
            f(self.mpc_fallback_rate),
            f(self.prediction_rmse_1s_m),
            f(self.prediction_rmse_2s_m),
            f(e.rmse(0, 0)),
            f(e.rmse(0, 1)),
            f(e.rmse(0, 2)),
            f(e.rmse(1, 0)),
            f(e.rmse(1, 1)),
            f(e.rmse(1, 2)),
            f(e.rmse(2, 0)),
            f(e.rmse(2, 1)),
            f(e.rmse(2, 2)),
        ]
    }
}

/// The summaries as CSV (header [`SUMMARY_COLUMNS`]; empty cells for undefined values).
pub fn summaries_csv(rows: &[DriverSummary]) -> String {
    let mut out = SUMMARY_COLUMNS.join(",") + "\n";
    for r in rows {
        out += &r.values().join(",");
        out.push('\n');
    }
    out
}

/// The summaries as a Markdown table ("-" for undefined values).
pub fn summaries_markdown(rows: &[DriverSummary]) -> String {
    let mut out = format!("| {} |\n|{}\n", SUMMARY_COLUMNS.join(" | "), " --- |".repeat(SUMMARY_COLUMNS.len()));
    for r in rows {
        let cells: Vec<String> = r.values().into_iter().map(|v| if v.is_empty() { "-".into() } else { v }).collect();
        out += &format!("| {} |\n", cells.join(" | "));
    }
    out
}

/// The key columns of the summaries as an aligned plain-text table for a terminal (at most ~120
/// characters wide for driver names of up to 16 characters); the full table is
/// [`summaries_markdown`] / [`summaries_csv`]. Undefined values show as `-`.
pub fn summaries_terminal(rows: &[DriverSummary]) -> String {
    let number = |v: f64, decimals: usize| if v.is_finite() { format!("{v:.decimals$}") } else { "-".to_owned() };
    let header = [
        "driver",
        "episodes",
        "collisions",
        "off-road",
        "min ellipse",
        "min dist m",
        "speed m/s",
        "jerk",
        "p99 us",
        "rmse 1s m",
    ];
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.driver.clone(),
                r.episodes.to_string(),
                number(r.collision_rate, 4),
                number(r.off_road_rate, 4),
                number(r.worst_min_ellipse_value, 3),
                number(r.worst_min_distance_m, 2),
                number(r.mean_speed_m_s, 2),
                number(r.mean_abs_jerk, 3),
                number(r.p99_solve_time_us, 0),
                number(r.prediction_rmse_1s_m, 3),
            ]
        })
        .collect();
    let widths: Vec<usize> = (0..header.len())
        .map(|c| table.iter().map(|row| row[c].len()).chain([header[c].len()]).max().unwrap_or(0))
        .collect();
    let line = |cells: Vec<&str>| -> String {
        let padded: Vec<String> = cells
            .iter()
            .enumerate()
            .map(
                |(c, cell)| {
                    if c == 0 {
                        format!("{cell:<w$}", w = widths[c])
                    } else {
                        format!("{cell:>w$}", w = widths[c])
                    }
                },
            )
            .collect();
        padded.join("  ").trim_end().to_owned() + "\n"
    };
    let mut out = line(header.to_vec());
    for row in &table {
        out += &line(row.iter().map(String::as_str).collect());
    }
    out
}

/// Rolls out `ev` against `tv` over the seeded randomised scenarios `seeds` (and the paper scenario first,
/// when `include_paper`), `steps` control periods each, in parallel; `on_episode` is called after each.
#[allow(clippy::too_many_arguments)]
pub fn evaluate_episodes(
    config: &crate::SimConfig,
    ev: &crate::DriverName,
    tv: &crate::DriverName,
    registry: &crate::DriverRegistry,
    seeds: &[u64],
    steps: usize,
    include_paper: bool,
    on_episode: impl Fn() + Sync,
) -> Result<Vec<EpisodeMetrics>, crate::EnvError> {
    use rayon::prelude::*;
    let run = |scenario: Option<u64>| -> Result<EpisodeMetrics, crate::EnvError> {
        let mut sim = crate::Simulation::with_named_drivers(config.clone(), ev, tv, registry)?;
        match scenario {
            Some(seed) => sim.reset(Some(seed))?,
            None => sim.reset_to(crate::Scenario::paper())?,
        };
        let metrics = EpisodeMetrics::from_trajectory(&crate::rollout(&mut sim, steps)?);
        on_episode();
        Ok(metrics)
    };
    let jobs: Vec<Option<u64>> =
        include_paper.then_some(None).into_iter().chain(seeds.iter().map(|&s| Some(s))).collect();
    jobs.into_par_iter().map(run).collect()
}
