//! Range checks shared by every crate's config validation, so that a bad field is reported the same
//! way everywhere: its dotted path and the rule it broke. Field names are `Display` so that callers can pass
//! `format_args!` paths, written out only for an error (validation runs on every environment restore).

use std::fmt::Display;

use crate::error::ConfigError;

pub fn require_at_most(field: impl Display, value: f64, max: f64) -> Result<(), ConfigError> {
    if value.abs() <= max {
        Ok(())
    } else {
        Err(ConfigError::new(
            field.to_string(),
            format!("must be at most {} in magnitude, got {}", shown(max), shown(value)),
        ))
    }
}

/// `value` as a message shows it: plainly in the everyday range, else in exponent form (Rust prints
/// 1e308 with all 309 digits).
pub fn shown(value: f64) -> String {
    if value != 0.0 && !(1e-4..1e7).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

pub fn require_positive(field: impl Display, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field.to_string(), format!("must be a finite number > 0, got {}", shown(value))))
    }
}

pub fn require_non_negative(field: impl Display, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field.to_string(), format!("must be a finite number >= 0, got {}", shown(value))))
    }
}

pub fn require_ordered(lo_field: impl Display, lo: f64, hi_field: impl Display, hi: f64) -> Result<(), ConfigError> {
    if !lo.is_finite() {
        return Err(ConfigError::new(lo_field.to_string(), format!("must be finite, got {lo}")));
    }
    if !hi.is_finite() {
        return Err(ConfigError::new(hi_field.to_string(), format!("must be finite, got {hi}")));
    }
    if lo >= hi {
        return Err(ConfigError::new(lo_field.to_string(), format!("must be below {hi_field} ({hi}), got {lo}")));
    }
    Ok(())
}
