"""The Python package against the Rust CLI: same scenario, same bytes."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

import lanechange_mpc

REPO = Path(__file__).resolve().parents[2]
CLI = REPO / "target" / "release" / "lanechange"


def test_paper_scenario_matches_the_cli_json(tmp_path: Path) -> None:
    subprocess.run([str(CLI), "paper", "--out", str(tmp_path)], check=True, capture_output=True)
    cli_json = (tmp_path / "paper_scenario.json").read_text()
    assert lanechange_mpc.paper_scenario_json() == cli_json


def test_paper_scenario_has_no_collision_and_the_ev_brakes() -> None:
    for driver in ["gru_mpc", "cv_mpc", "oracle_mpc"]:
        t = lanechange_mpc.paper_scenario(ev_driver=driver)
        assert t["dt"] == 0.2 and t["ev_driver"] == driver
        assert len(t["ev_states"]) == 12
        assert t["collision"] is False
        assert abs(t["tv_states"][-1][1] - 7.875) < 0.3
    speeds = [s[3] for s in lanechange_mpc.paper_scenario(ev_driver="cv_mpc")["ev_states"]]
    assert min(speeds) < 19.5 and speeds[-1] > min(speeds)


def test_invalid_config_raises_value_error_naming_the_field() -> None:
    with pytest.raises(ValueError, match="ev_mpc.horizon"):
        lanechange_mpc.paper_scenario(config={"ev_mpc": {"horizon": 0}})
    with pytest.raises(ValueError, match="unknown driver"):
        lanechange_mpc.paper_scenario(ev_driver="lstm_mpc")
    with pytest.raises(ValueError, match="invalid config"):
        lanechange_mpc.paper_scenario(config={"road": {"lanes": 4}})


def test_driver_names_and_version() -> None:
    assert {"mpc", "gru_mpc", "cv_mpc", "oracle_mpc", "scripted", "constant_speed", "external"} <= set(lanechange_mpc.driver_names())
    assert lanechange_mpc.__version__ == "0.1.0"
    assert json.loads(lanechange_mpc.paper_scenario_json(steps=2))["ev_inputs"].__len__() == 2
