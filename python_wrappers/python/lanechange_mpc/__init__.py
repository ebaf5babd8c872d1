"""LaneChangeMPC: a Rust-core two-vehicle highway lane-change simulation with the MPC of
Dang et al. 2023 ("Incorporating Target Vehicle Trajectories Predicted by Deep Learning Into Model
Predictive Controlled Vehicles")."""

from __future__ import annotations

import json
from typing import Any

from lanechange_mpc._core import __version__, driver_names, paper_scenario_json

__all__ = ["__version__", "driver_names", "paper_scenario", "paper_scenario_json"]


def paper_scenario(ev_driver: str = "gru_mpc", steps: int = 11, config: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the paper's scenario and return its trajectory.

    :param ev_driver: EV driver, one of :func:`driver_names` with a safety constraint (``"gru_mpc"``,
        ``"cv_mpc"``, ``"oracle_mpc"``).
    :param steps: number of 0.2 s control periods (the paper shows 11).
    :param config: optional simulation config; missing fields take the paper's values.
    :return: the trajectory (keys ``dt``, ``ev_states``, ``tv_states``, ``ev_inputs``, ``tv_predictions``,
        ``collision``, ``min_ellipse_value``, ...).
    :raises ValueError: for an unknown driver or an invalid config (the message names the field).
    """
    text = paper_scenario_json(ev_driver, steps, None if config is None else json.dumps(config))
    return json.loads(text)
