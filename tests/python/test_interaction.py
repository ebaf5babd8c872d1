"""The interactive drivers from Python: the reactive TV and the game driver in every form, their infos and
config errors, the PettingZoo two-player game baseline, and the red-team and RL entry points."""

import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import kill_when_written

import lanechange_mpc
from lanechange_mpc import rllib_train
from lanechange_mpc.red_team import main as red_team


def test_the_new_drivers_are_listed_and_selectable_for_either_vehicle():
    assert {"reactive_mpc", "game_mpc"} <= set(lanechange_mpc.driver_names())
    for kwargs in ({"tv_driver": "reactive_mpc"}, {"tv_driver": "game_mpc"}, {"agent": "tv", "ev_driver": "game_mpc"}):
        env = gym.make("LaneChangeMPC-v0", **kwargs)
        env.reset(seed=3)
        for _ in range(5):
            _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
            assert not (terminated or truncated)
        other = "ev_mpc" if kwargs.get("agent") == "tv" else "tv_mpc"
        assert info[other]["status"] == "solved"
        assert ("game" in info[other]) == (kwargs.get("tv_driver", kwargs.get("ev_driver")) == "game_mpc")


def test_a_game_drivers_iterated_best_response_is_in_the_infos_of_every_form():
    env = gym.make("LaneChangeMPC-v0", tv_driver="game_mpc")
    env.reset(options={"scenario": "paper"})
    _, _, _, _, info = env.step(np.zeros(2))
    game = info["tv_mpc"]["game"]
    assert 1 <= game["rounds"] <= 5 and game["converged"] == (game["residual_m"] <= 1e-2)
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", tv_driver="game_mpc")
    vec.reset(seed=0)
    _, _, _, _, infos = vec.step(np.zeros((2, 2)))
    rounds = infos["tv_mpc"]["game"]["rounds"]
    assert rounds.shape == (2,) and np.all((rounds >= 1) & (rounds <= 5))
    assert infos["tv_mpc"]["game"]["converged"].dtype == np.bool_


def test_the_reactive_tvs_lane_change_phase_is_in_the_infos_of_the_single_vector_and_sb3_forms():
    # The paper scenario's cut-in is due at once; the EV keeps its lane ahead, so the reactive TV
    # begins and completes it.
    env = gym.make("LaneChangeMPC-v0", tv_driver="reactive_mpc")
    env.reset(options={"scenario": "paper"})
    phases = [env.step(np.zeros(2))[4]["tv_mpc"]["lane_change"] for _ in range(30)]
    assert set(phases) <= {"not_due", "waiting", "changing", "aborted", "completed"}
    assert phases[0] == "changing" and phases[-1] == "completed"
    # As docs/interaction.md says: beside an EV that keeps its speed the TV begins, aborts at the next
    # decision and waits to the end.
    env.reset(options={"scenario": "paper"})
    kept_speed = [env.step(env.unwrapped.baseline_action("constant_speed"))[4]["tv_mpc"]["lane_change"] for _ in range(50)]
    assert [p for k, p in enumerate(kept_speed) if k == 0 or p != kept_speed[k - 1]] == ["changing", "aborted", "waiting"]
    paper_tv = gym.make("LaneChangeMPC-v0")
    paper_tv.reset(options={"scenario": "paper"})
    assert "lane_change" not in paper_tv.step(np.zeros(2))[4]["tv_mpc"]
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", tv_driver="reactive_mpc")
    vec.reset(seed=0)
    _, _, _, _, infos = vec.step(np.zeros((2, 2)))
    lane_change = infos["tv_mpc"]["lane_change"]
    assert lane_change.shape == (2,) and set(lane_change) <= {"not_due", "waiting", "changing"} and infos["tv_mpc"]["_lane_change"].all()
    from lanechange_mpc.sb3 import make_vec_env

    sb3 = make_vec_env(2, tv_driver="reactive_mpc")
    sb3.reset()
    assert all(i["tv_mpc"]["lane_change"] in {"not_due", "waiting", "changing"} for i in sb3.step(np.zeros((2, 2)))[3])


@pytest.mark.parametrize(
    "sim_config, field",
    [
        ({"reactive": {"politeness": -1.0}}, "reactive.politeness"),
        ({"reactive": {"mpc": {"horizon": 0}}}, "reactive.mpc.horizon"),
        ({"game": {"max_rounds": 0}}, "game.max_rounds"),
        ({"game": {"tolerance_m": float("nan")}}, "game.tolerance_m"),
        # Finite but beyond any driver: a mistaken unit, refused rather than driven with.
        ({"reactive": {"politeness": 1e300}}, "reactive.politeness"),
        ({"reactive": {"threshold_m_s2": 1e30}}, "reactive.threshold_m_s2"),
        ({"reactive": {"wish_bias_m_s2": 1e30}}, "reactive.wish_bias_m_s2"),
        ({"reactive": {"safety": {"min_gap_m": 1e12}}}, "reactive.safety.min_gap_m"),
        ({"reactive": {"safety": {"max_imposed_braking_m_s2": 1e300}}}, "reactive.safety.max_imposed_braking_m_s2"),
        ({"scenario": {"gap_acceptance": {"min_gap_m": 5000.0}}}, "scenario.gap_acceptance.min_gap_m"),
        ({"game": {"tolerance_m": 1e300}}, "game.tolerance_m"),
    ],
)
def test_bad_interaction_settings_name_their_field(sim_config, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        gym.make("LaneChangeMPC-v0", tv_driver="reactive_mpc", sim_config=sim_config)


def test_two_game_baselines_drive_the_pettingzoo_game_without_collision():
    env = lanechange_mpc.parallel_env()
    env.reset(options={"scenario": "paper"})
    for _ in range(50):
        actions = {agent: env.baseline_action(agent, "game_mpc") for agent in env.agents}
        _, _, terminations, truncations, infos = env.step(actions)
        assert not any(terminations.values())
        if any(truncations.values()):
            break
    assert not infos["ev"]["collision"]


def test_a_red_team_sweep_writes_its_table_and_reuses_finished_runs(tmp_path):
    argv = ["--timesteps", "64", "--seeds", "0", "--eval-episodes", "1", "--drivers", "gru_mpc_defensive", "--out", str(tmp_path)]
    rows = red_team(argv)
    assert [r["ev"] for r in rows] == ["gru_mpc_defensive"]
    run = json.loads((tmp_path / "gru_mpc_defensive" / "seed0" / "run.json").read_text())
    assert run["agent"] == "tv" and run["opponent"] == {"ev_driver": "gru_mpc"} and run["sim_config"] == {"ev_mpc": "defensive"}
    assert [s["driver"] for s in run["summaries"]] == ["ppo_tv", "tv_mpc", "tv_reactive_mpc", "tv_game_mpc"]
    assert "gru_mpc_defensive" in (tmp_path / "results.md").read_text()
    # A run recorded before a baseline TV was in the tables gets that row's rate evaluated afresh: the
    # rate its table has.
    from lanechange_mpc.red_team import baseline_collision_rate

    for tv in ("mpc", "game_mpc"):
        recorded = next(s for s in run["summaries"] if s["driver"] == f"tv_{tv}")
        older = dict(run, summaries=[s for s in run["summaries"] if s is not recorded])
        assert baseline_collision_rate(older, tv) == recorded["collision_rate"] == rows[0][f"tv_{tv}_collision_rate"]
    # A second sweep finds the run and trains nothing (the model file stays as it was).
    model = tmp_path / "gru_mpc_defensive" / "seed0" / "model.zip"
    stamp = model.stat().st_mtime_ns
    assert red_team(argv) == rows and model.stat().st_mtime_ns == stamp


def test_rllib_train_passes_the_opponent_action_and_observation_to_its_environments():
    args, _ = rllib_train.parse_args(
        ["--algo", "ppo", "--action", "meta", "--observation", "history", "--tv-driver", "reactive_mpc", "--ev-mpc", "defensive", "--out", "x"]
    )
    assert rllib_train.env_config_of(args) == {
        "agent": "ev",
        "action": "meta",
        "observation": "history",
        "tv_driver": "reactive_mpc",
        "sim_config": {"ev_mpc": "defensive"},
    }
    env = rllib_train.make_rllib_env(rllib_train.env_config_of(args))
    assert isinstance(env.action_space, gym.spaces.Discrete)
    with pytest.raises(SystemExit):
        rllib_train.parse_args(["--algo", "sac", "--action", "meta", "--out", "x"])


def test_a_killed_ppo_run_resumes_from_its_checkpoint_to_its_budget(tmp_path):
    import csv
    import sys

    from lanechange_mpc import sb3_compare

    out = tmp_path / "run"
    budget = 8192
    command = [sys.executable, "-m", "lanechange_mpc.sb3_compare", "--algo", "ppo", "--timesteps", str(budget), "--n-envs", "2"]
    command += ["--checkpoint-every", "1024", "--eval-episodes", "1", "--out", str(out)]
    state = out / "checkpoint" / "checkpoint.json"
    kill_when_written(command, state)
    killed_at = json.loads(state.read_text())["num_timesteps"]
    assert 0 < killed_at < budget and not (out / "run.json").exists()
    run = sb3_compare.main(["--resume", str(out)])
    assert run["timesteps"] == budget and run["trained_timesteps"] >= budget
    assert run["resumed_at"] and run["resumed_at"][0] >= killed_at
    assert json.loads((out / "run.json").read_text())["resumed_at"] == run["resumed_at"]
    with open(out / "progress.csv", newline="") as f:
        steps = [float(r["time/total_timesteps"]) for r in csv.DictReader(f) if r.get("time/total_timesteps")]
    assert steps == sorted(steps) and steps[-1] >= budget, steps
    with pytest.raises(SystemExit):
        sb3_compare.main(["--resume", str(tmp_path / "nothing")])


def test_a_reactive_driver_on_a_users_predictor_equals_the_built_in_one():
    """The reactive TV with a numpy constant-velocity predictor plugged in from Python drives exactly as
    ``reactive_mpc`` (whose predictor is the built-in constant velocity)."""
    from test_own_predictor import NumpyConstantVelocity

    mine = lanechange_mpc.MpcDriver(NumpyConstantVelocity(), reactive=True)
    assert mine.name == "reactive_numpy_cv_mpc" and mine.spec()[3] is True
    runs = []
    for driver in ("reactive_mpc", mine):
        env = gym.make("LaneChangeMPC-v0", tv_driver=driver, sim_config={"scenario": {"gap_acceptance": None}})
        env.reset(seed=11)
        states = []
        for _ in range(30):
            _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
            states.append(info["tv_state"])
            if terminated or truncated:
                break
        runs.append(np.array(states))
    np.testing.assert_allclose(runs[1], runs[0], rtol=0, atol=1e-9)
    assert np.ptp(runs[0][:, 1]) > 1.0, "the TV changed lanes in this episode"


def test_the_game_tv_faces_an_agent_faster_than_any_mpc_speed_bound() -> None:
    # The plant does not cap an agent's speed; the game driver's model of it starts at that speed.
    from lanechange_mpc.env import LaneChangeEnv

    env = LaneChangeEnv(tv_driver="game_mpc", max_episode_steps=400)
    env.reset(seed=0)
    speed = 0.0
    for _ in range(130):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
        speed = info["ev_state"][3]
        if terminated or truncated:
            break
    assert speed > 150.0, "the agent got past every MPC speed bound without the game driver failing"
