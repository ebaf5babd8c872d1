//! `rgb_array` frames of an environment, with bounded size and HUD text.

use env::agent::{render_rgb, AgentEnv as RustAgentEnv, MAX_RENDER_SIDE, MIN_RENDER_SIDE};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;

use crate::errors::guarded;

/// Most HUD lines, and characters per line, a frame accepts (bounded drawing work).
pub const MAX_HUD_LINES: usize = 16;
pub const MAX_HUD_LINE_CHARS: usize = 200;

/// The frame of `env` as `uint8 (height, width, 3)` with `hud` text lines; sides outside
/// [`MIN_RENDER_SIDE`]`..=`[`MAX_RENDER_SIDE`] and HUDs beyond [`MAX_HUD_LINES`] x [`MAX_HUD_LINE_CHARS`]
/// are refused.
pub fn frame<'py>(
    py: Python<'py>,
    env: &RustAgentEnv,
    width: u32,
    height: u32,
    hud: &[String],
) -> PyResult<Bound<'py, PyAny>> {
    if env.simulation().scenario().is_none() {
        return Err(crate::errors::EpisodeStateError::new_err("call reset before render"));
    }
    let sides = MIN_RENDER_SIDE..=MAX_RENDER_SIDE;
    if !sides.contains(&width) || !sides.contains(&height) {
        return Err(crate::errors::ConfigError::new_err(format!(
            "invalid config field `render_width`/`render_height`: each must be in {MIN_RENDER_SIDE}..={MAX_RENDER_SIDE}, got {width} x {height}"
        )));
    }
    if hud.len() > MAX_HUD_LINES || hud.iter().any(|l| l.chars().count() > MAX_HUD_LINE_CHARS) {
        return Err(crate::errors::ConfigError::new_err(format!(
            "invalid config field `hud`: at most {MAX_HUD_LINES} lines of at most {MAX_HUD_LINE_CHARS} characters"
        )));
    }
    let pixels = guarded(|| Ok(render_rgb(env.simulation(), env.last_tv_prediction(), width, height, hud)))?;
    Ok(PyArray1::from_vec(py, pixels).reshape([height as usize, width as usize, 3])?.into_any())
}
