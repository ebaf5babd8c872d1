//! Simulation settings. Defaults reproduce the paper (SPEC sections 1-3).

use controller::validation::require_positive;
use controller::{BicycleModel, MpcConfig};
use serde::{Deserialize, Serialize};

use crate::drivers::{GameConfig, ReactiveConfig};
use crate::error::EnvError;
use crate::geometry::Footprint;
use crate::road::Road;
use crate::scenario::ScenarioDistribution;
use crate::simulation::Role;

/// Everything about the world and the vehicles' MPCs; drivers are chosen separately.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Control period `T`: inputs are held this long, seconds. Paper: 0.2.
    pub control_period_s: f64,
    /// RK4 step of the plant, seconds. Default 0.05 (4 steps per control period).
    pub integration_step_s: f64,
    /// Spacing of the recorded position histories, seconds (the predictor's data spacing). Default 0.1.
    pub history_dt_s: f64,
    /// Number of positions kept per vehicle history (the GRU's `M`). Default 30.
    pub history_len: usize,
    pub road: Road,
    pub footprint: Footprint,
    /// Plant model of both vehicles.
    pub vehicle: BicycleModel,
    /// MPC of the ego vehicle's MPC drivers; its input bounds are also the EV's physical input limits.
    /// In JSON either the fields or a preset name (`"paper"`, `"comfort"`, `"defensive"`, `"hedged"`).
    #[serde(deserialize_with = "mpc_config_or_preset")]
    pub ev_mpc: MpcConfig,
    /// MPC of the target vehicle's MPC drivers; its input bounds are also the TV's physical input limits.
    /// Like `ev_mpc`, the fields or a preset name.
    #[serde(deserialize_with = "mpc_config_or_preset")]
    pub tv_mpc: MpcConfig,
    /// Randomisation used by `reset` with a seed.
    pub scenario: ScenarioDistribution,
    /// The lane-change decision of `reactive_mpc` drivers (MOBIL's parameters).
    pub reactive: ReactiveConfig,
    /// The iterated best response of `game_mpc` drivers.
    pub game: GameConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            control_period_s: controller::PAPER_SAMPLING_TIME_S,
            integration_step_s: 0.05,
            history_dt_s: 0.1,
            history_len: 30,
            road: Road::default(),
            footprint: Footprint::default(),
            vehicle: BicycleModel::default(),
            ev_mpc: MpcConfig::default(),
            tv_mpc: MpcConfig::default(),
            scenario: ScenarioDistribution::default(),
            reactive: ReactiveConfig::default(),
            game: GameConfig::default(),
        }
    }
}

/// An [`MpcConfig`] given by its fields, or by the name of one of [`MpcConfig::preset_names`]. A visitor rather
/// than an intermediate JSON value, so that errors inside the fields keep their path (`ev_mpc.horizon`).
pub fn mpc_config_or_preset<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<MpcConfig, D::Error> {
    struct PresetOrFields;

    impl<'de> serde::de::Visitor<'de> for PresetOrFields {
        type Value = MpcConfig;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(
                f,
                "MPC config fields or a preset name ({})",
                MpcConfig::preset_names().collect::<Vec<_>>().join(", ")
            )
        }

        fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<MpcConfig, E> {
            MpcConfig::preset(name).map_err(|e| E::custom(e.reason))
        }

        fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<MpcConfig, A::Error> {
            MpcConfig::deserialize(serde::de::value::MapAccessDeserializer::new(map))
        }
    }

    deserializer.deserialize_any(PresetOrFields)
}

/// A config parse error's text in the words of someone writing JSON or a Python dict: serde names the
/// Rust type a field has ("expected usize", "expected f64"), which says nothing to them, and calls the
/// elements beyond a fixed-length array's end "trailing characters" (within a value, the only place the
/// phrase comes from: the config readers refuse text after the value in words of their own).
pub fn plain_parse_error(message: &str) -> String {
    // The narrower integers keep their bound: "integer `8589934592`, expected a non-negative integer"
    // would contradict itself.
    const RUST_TYPES: [(&str, &str); 9] = [
        ("usize", "a non-negative integer"),
        ("u64", "a non-negative integer"),
        ("u32", "a non-negative integer at most 4294967295"),
        ("u16", "a non-negative integer at most 65535"),
        ("u8", "a non-negative integer at most 255"),
        ("i64", "an integer"),
        ("i32", "an integer from -2147483648 to 2147483647"),
        ("f64", "a number"),
        ("f32", "a number"),
    ];
    let message = message.replace("trailing characters", "more elements than the field's fixed length");
    RUST_TYPES
        .iter()
        .fold(message, |text, (rust, plain)| text.replace(&format!("expected {rust}"), &format!("expected {plain}")))
}

/// `value / unit` when it is a whole number (within 1e-9), else `None`.
fn whole_ratio(value: f64, unit: f64) -> Option<usize> {
    let r = value / unit;
    ((r - r.round()).abs() < 1e-9 && r.round() >= 1.0).then(|| r.round() as usize)
}

/// Most RK4 substeps per control period (`control_period_s / integration_step_s`): bounds the work of one
/// `step`.
pub const MAX_SUBSTEPS_PER_PERIOD: f64 = 10_000.0;

impl SimConfig {
    pub fn validate(&self) -> Result<(), EnvError> {
        for (field, v) in [
            ("control_period_s", self.control_period_s),
            ("integration_step_s", self.integration_step_s),
            ("history_dt_s", self.history_dt_s),
        ] {
            require_positive(field, v)?;
        }
        // The MPCs' sampling time follows the control period (`resolve_mpc`), within the controller's bound.
        controller::validation::require_at_most("control_period_s", self.control_period_s, controller::MAX_DT_S)?;
        if self.control_period_s / self.integration_step_s > MAX_SUBSTEPS_PER_PERIOD {
            return Err(EnvError::config(
                "integration_step_s",
                format!(
                    "control_period_s ({}) / integration_step_s ({}) gives {:.3e} RK4 steps per control period, more \
                     than the limit of {MAX_SUBSTEPS_PER_PERIOD}",
                    self.control_period_s,
                    self.integration_step_s,
                    self.control_period_s / self.integration_step_s
                ),
            ));
        }
        if whole_ratio(self.history_dt_s, self.integration_step_s).is_none() {
            return Err(EnvError::config(
                "history_dt_s",
                format!(
                    "must be a whole multiple of integration_step_s ({}), got {}",
                    self.integration_step_s, self.history_dt_s
                ),
            ));
        }
        if whole_ratio(self.control_period_s, self.history_dt_s).is_none() {
            return Err(EnvError::config(
                "control_period_s",
                format!(
                    "must be a whole multiple of history_dt_s ({}), got {}",
                    self.history_dt_s, self.control_period_s
                ),
            ));
        }
        if self.history_len < 2 || self.history_len > 1000 {
            return Err(EnvError::config("history_len", format!("must be in 2..=1000, got {}", self.history_len)));
        }
        crate::road::validate_road(&self.road)?;
        self.footprint.validate()?;
        // The MPCs' default lateral bounds keep half a vehicle inside each road edge, and the lane-centre
        // references a vehicle clear of the lanes beside it.
        if self.footprint.width > self.road.lane_width {
            return Err(EnvError::config(
                "road.lane_width",
                format!(
                    "must be at least footprint.width ({} m), so that a vehicle fits in its lane, got {}",
                    self.footprint.width, self.road.lane_width
                ),
            ));
        }
        self.vehicle.validate().map_err(|e| EnvError::config(e.field, e.reason))?;
        self.validate_mpc("ev_mpc", &self.ev_mpc)?;
        self.validate_mpc("tv_mpc", &self.tv_mpc)?;
        self.validate_mpc("reactive.mpc", &self.reactive.mpc)?;
        self.reactive.validate()?;
        self.validate_mpc("game.tv_mpc", &self.game.tv_mpc)?;
        self.game.validate()?;
        self.scenario.validate()
    }

    /// Checks an MPC config for use in this simulation (its own limits, its sampling time, its lateral
    /// bounds on the road); `prefix` roots the field names (`ev_mpc`, or a registered driver's).
    pub fn validate_mpc(&self, prefix: &str, mpc: &MpcConfig) -> Result<(), EnvError> {
        mpc.validate().map_err(|e| EnvError::from_controller_config(prefix, e))?;
        // The plan shift between calls, the warm start and the oracle's look-ahead all advance by one
        // control period per MPC step: the MPC's sampling time is the control period. Unset, it follows
        // (`resolve_mpc`); set, it must agree.
        if let Some(dt) = mpc.dt.filter(|dt| (dt - self.control_period_s).abs() > 1e-12) {
            return Err(EnvError::config(
                format!("{prefix}.dt"),
                format!(
                    "must equal control_period_s ({}) or be left unset to follow it, got {dt}",
                    self.control_period_s
                ),
            ));
        }
        let (y_min, y_max) = self.lateral_bounds(mpc);
        if y_min < 0.0 || y_max > self.road.width() {
            return Err(EnvError::config(
                format!("{prefix}.bounds.y_max"),
                format!("lateral bounds must lie on the road [0, {}], got [{y_min}, {y_max}]", self.road.width()),
            ));
        }
        Ok(())
    }

    /// The MPC config of `role`'s vehicle resolved on this simulation: an unset sampling time is the
    /// control period, unset lateral bounds follow the road, half the vehicle width inside each edge (the
    /// paper's 1.0 / 14.75 on its road). Drivers are built from this, so another control period or a wider
    /// road is usable by the MPCs without touching their configs.
    pub fn mpc(&self, role: Role) -> MpcConfig {
        self.resolve_mpc(if role == Role::Ev { self.ev_mpc.clone() } else { self.tv_mpc.clone() })
    }

    /// `mpc` with its unset sampling time and lateral bounds following this simulation (see
    /// [`mpc`](Self::mpc)).
    pub fn resolve_mpc(&self, mut mpc: MpcConfig) -> MpcConfig {
        mpc.dt.get_or_insert(self.control_period_s);
        let (y_min, y_max) = self.lateral_bounds(&mpc);
        (mpc.bounds.y_min, mpc.bounds.y_max) = (Some(y_min), Some(y_max));
        mpc
    }

    fn lateral_bounds(&self, mpc: &MpcConfig) -> (f64, f64) {
        let margin = 0.5 * self.footprint.width;
        (mpc.bounds.y_min.unwrap_or(margin), mpc.bounds.y_max.unwrap_or(self.road.width() - margin))
    }

    /// RK4 steps per control period.
    pub fn substeps_per_period(&self) -> usize {
        whole_ratio(self.control_period_s, self.integration_step_s).unwrap_or(1)
    }

    /// RK4 steps between two history samples.
    pub fn substeps_per_history_sample(&self) -> usize {
        whole_ratio(self.history_dt_s, self.integration_step_s).unwrap_or(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_errors_name_json_types_instead_of_rust_ones() {
        let message = |json: &str| plain_parse_error(&serde_json::from_str::<SimConfig>(json).unwrap_err().to_string());
        assert!(message(r#"{"history_len": -1}"#).contains("expected a non-negative integer"));
        assert!(message(r#"{"control_period_s": "x"}"#).contains("expected a number"));
        let u32_field = r#"{"ev_mpc": {"solver": {"condensed": {"max_dual_iterations": 8589934592}}}}"#;
        assert!(
            message(u32_field).contains("expected a non-negative integer at most 4294967295"),
            "{}",
            message(u32_field)
        );
        // Text that names no Rust type is kept as it is.
        assert_eq!(plain_parse_error("expected a preset name"), "expected a preset name");
        // An array one element too long (`[f64; 2]`), read as the config readers read: one value.
        let too_long = r#"{"ev_mpc": {"weights": {"input_rate": [1, 2, 3]}}}"#;
        let error = SimConfig::deserialize(&mut serde_json::Deserializer::from_str(too_long)).unwrap_err();
        assert!(plain_parse_error(&error.to_string()).starts_with("more elements than the field's fixed length"));
    }
}
