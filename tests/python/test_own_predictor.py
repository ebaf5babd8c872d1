"""Your own predictor in the loop: ``Mpc`` from Python, the built-in predictors, the ``Predictor``
protocol in every form, the evaluation, state copies and bad predictors."""

from __future__ import annotations

import copy
import json
import math
import pickle
import subprocess
import threading
import time
import warnings

import gymnasium as gym
import numpy as np
import pytest
from conftest import REPO, cli

import lanechange_mpc
from lanechange_mpc import DriverError, Mpc, MpcDriver, predictors
from lanechange_mpc.bench import BatchedNumpyConstantVelocity
from lanechange_mpc.evaluate import evaluate, evaluate_drivers
from lanechange_mpc.policies import MpcPolicy


class NumpyConstantVelocity:
    """The constant-velocity prediction written in numpy (the built-in one's formula, term for term)."""

    name = "numpy_cv"

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, request: predictors.PredictionRequest) -> np.ndarray:
        self.calls += 1
        x, y = request.position
        d = np.arange(1, request.steps + 1) * request.step_dt_s * request.speed
        return np.stack([x + d * math.cos(request.heading), y + d * math.sin(request.heading)], axis=1)


class Broken:
    """A predictor that fails the way ``mode`` says, from its ``after``-th call on."""

    def __init__(self, mode: str, after: int = 0) -> None:
        self.mode, self.after, self.calls = mode, after, 0
        self.name = f"broken_{mode}"

    def predict(self, request):
        self.calls += 1
        good = NumpyConstantVelocity().predict(request)
        if self.calls <= self.after:
            return good
        if self.mode == "raises":
            raise RuntimeError("model exploded")
        if self.mode == "shape":
            return good[:, :1]
        if self.mode == "steps":
            return good[:-1]
        if self.mode == "nan":
            good[3, 1] = np.nan
            return good
        if self.mode == "inf":
            good[0, 0] = np.inf
            return good
        if self.mode == "complex":  # numpy would drop the imaginary part with a warning
            return good + 1j
        if self.mode == "text":  # numpy would parse the strings
            return good.astype(str).tolist()
        if self.mode == "huge":  # finite, but its squared error would overflow the evaluation's metrics
            good[5, 0] = 1e300
            return good
        return "not an array"


def assert_close(a, b, what: str) -> None:
    """``a == b`` to 1e-9 in every number of nested lists and dicts (NaN equal to NaN)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), what
        for key in a:
            assert_close(a[key], b[key], f"{what}.{key}")
    elif isinstance(a, list):
        assert len(a) == len(b), what
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f"{what}[{i}]")
    else:
        assert a == pytest.approx(b, abs=1e-9, nan_ok=True), what


def paper_problem(with_tv: bool = True) -> dict:
    tv = [[36.0 + 3.6 * k, min(2.625 + 0.8 * k, 7.875)] for k in range(1, 11)]
    problem = {"state": [28.0, 7.875, 0.0, 20.0], "y_ref": 7.875, "v_ref": 20.0, "previous_input": [0.5, -0.01]}
    if with_tv:
        problem["tv_positions"] = tv
    return problem


@pytest.mark.parametrize("preset", ["paper", "defensive"])
def test_a_python_solve_equals_the_rust_mpc_bit_for_bit(tmp_path, preset):
    problem = {**paper_problem(), "config": Mpc(preset).config}
    path = tmp_path / "problem.json"
    path.write_text(json.dumps(problem))
    rust = json.loads(subprocess.run([cli(), "mpc", "--problem", str(path)], check=True, capture_output=True, text=True).stdout)
    mpc = Mpc(preset)
    s = mpc.solve(problem["state"], np.array(problem["tv_positions"]), y_ref=7.875, v_ref=20.0, previous_input=problem["previous_input"])
    assert s.inputs.tolist() == rust["inputs"]
    assert s.states.tolist() == rust["states"]
    assert s.safety_slacks.tolist() == rust["slacks"] and s.status == rust["status"] and s.iterations == rust["iterations"]
    assert s.first_input.tolist() == s.inputs[0].tolist() and s.states.shape == (11, 4) and s.inputs.shape == (10, 2)
    assert s.max_safety_slack == max(rust["slacks"]) and s.backend == rust["backend"] and s.solve_time_us > 0


def test_the_cli_solves_with_an_alternative_prediction_as_python_does(tmp_path):
    problem = paper_problem()
    cutting_in = [[x - 2.0, 7.875] for x, _ in problem["tv_positions"]]  # already in the EV's lane, nearer
    path = tmp_path / "problem.json"
    path.write_text(json.dumps({**problem, "alternative_tv_positions": cutting_in}))
    rust = json.loads(subprocess.run([cli(), "mpc", "--problem", str(path)], check=True, capture_output=True, text=True).stdout)
    tv = np.array(problem["tv_positions"])
    s = Mpc().solve(
        problem["state"], tv, y_ref=7.875, v_ref=20.0, previous_input=problem["previous_input"], alternative_prediction=np.array(cutting_in)
    )
    assert s.inputs.tolist() == rust["inputs"]
    alone = Mpc().solve(problem["state"], tv, y_ref=7.875, v_ref=20.0, previous_input=problem["previous_input"])
    assert alone.inputs.tolist() != rust["inputs"], "the alternative is the nearer prediction: it binds"


def test_mpc_accepts_the_prediction_with_or_without_the_current_position_and_names_bad_input():
    tv = np.array(paper_problem()["tv_positions"])
    with_now = np.vstack([[36.0, 2.625], tv])
    a, b = Mpc().solve([28, 7.875, 0, 20], tv), Mpc().solve([28, 7.875, 0, 20], with_now)
    assert a.inputs.tolist() == b.inputs.tolist()
    assert Mpc().solve([28, 7.875, 0, 20]).safety_slacks.size == 0
    with pytest.raises(lanechange_mpc.ConfigError, match="horizon"):
        Mpc({"horizon": 0})
    with pytest.raises(lanechange_mpc.ConfigError, match="preset"):
        Mpc("sporty")
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`prediction` must have shape \(10, 2\)"):
        Mpc().solve([28, 7.875, 0, 20], tv[:7])
    with pytest.raises(lanechange_mpc.ConfigError, match="state"):
        Mpc().solve([28, 7.875, np.nan, 20])
    assert Mpc({"horizon": 12}).horizon == 12 and Mpc("defensive").config != Mpc("paper").config


def test_warm_start_false_forgets_the_previous_call():
    tv = np.array(paper_problem()["tv_positions"])
    state = [28.0, 7.875, 0.0, 20.0]
    warm = Mpc()
    warm.solve(state, tv)
    cold_again = warm.solve(state, tv + 1.0, warm_start=False)
    fresh = Mpc().solve(state, tv + 1.0)
    assert cold_again.inputs.tolist() == fresh.inputs.tolist() and cold_again.iterations == fresh.iterations


def test_solve_batch_equals_one_solve_per_row_and_keeps_a_warm_start_per_row():
    rng = np.random.default_rng(3)
    b = 40
    states = np.column_stack([rng.uniform(0, 20, b), rng.uniform(3, 12, b), rng.uniform(-0.05, 0.05, b), rng.uniform(15, 25, b)])
    tvs = np.stack([np.column_stack([s[0] + 8 + 3.6 * np.arange(1, 11), np.full(10, s[1] + rng.uniform(-4, 4))]) for s in states])
    mpc = Mpc("defensive")
    first = mpc.solve_batch(states, tvs, y_ref=7.875, v_ref=20.0, threads=2)
    second = mpc.solve_batch(states + [0.5, 0, 0, 0], tvs + [4.0, 0.0], y_ref=7.875, v_ref=20.0)
    assert first.inputs.shape == (b, 10, 2) and first.states.shape == (b, 11, 4) and len(first.status) == b
    for i in range(b):
        row = Mpc("defensive")
        one = row.solve(states[i], tvs[i])
        two = row.solve(states[i] + [0.5, 0, 0, 0], tvs[i] + [4.0, 0.0])
        assert first.inputs[i].tolist() == one.inputs.tolist()
        assert second.inputs[i].tolist() == two.inputs.tolist() and second.iterations[i] == two.iterations
    assert first[0].inputs.tolist() == first.inputs[0].tolist()
    with pytest.raises(lanechange_mpc.ConfigError, match="predictions"):
        mpc.solve_batch(states, tvs[:, :5])


def test_a_refused_batch_changes_no_row_and_names_the_row():
    cfg = {"safety": {"linearization": "previous_plan"}}
    rng = np.random.default_rng(5)
    states = np.column_stack([rng.uniform(0, 20, 8), np.full(8, 7.875), np.zeros(8), rng.uniform(15, 25, 8)])
    tvs = np.stack([np.column_stack([s[0] + 10 + 3.6 * np.arange(1, 11), np.full(10, 5.0)]) for s in states])
    untouched, refused = Mpc(cfg), Mpc(cfg)
    untouched.solve_batch(states, tvs)
    refused.solve_batch(states, tvs)
    bad = states.copy()
    bad[-1, 3] = -1.0
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`states\[7\]`"):
        refused.solve_batch(bad, tvs - [0.0, 5.0])
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`predictions\[2\]`"):
        refused.solve_batch(states, np.where(np.arange(8)[:, None, None] == 2, 2e9, tvs))
    # NaN and infinity too: the row, not only the argument.
    nan_state, nan_prediction = states.copy(), tvs.copy()
    nan_state[5, 1], nan_prediction[3, 4, 0] = np.nan, np.inf
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`states\[5\]` must be finite"):
        refused.solve_batch(nan_state, tvs)
    with pytest.raises(lanechange_mpc.ConfigError, match=r"`predictions\[3\]` must be finite"):
        refused.solve_batch(states, nan_prediction)
    moved = (states + [4.0, 0, 0, 0], tvs + [4.0, 0.0])
    assert refused.solve_batch(*moved).inputs.tolist() == untouched.solve_batch(*moved).inputs.tolist()


@pytest.mark.parametrize(
    "call",
    [
        lambda m: m.solve([np.complex128(28 + 5j), 7.875, 0, 20]),
        lambda m: m.solve([28, 7.875, 0, 20], previous_input=[np.True_, 0.0]),
        lambda m: m.solve([28, 7.875, 0, 20], np.array([[str(30 + k), "8"] for k in range(10)], dtype=object)),
        lambda m: m.solve_batch(np.tile([28, 7.875, 0, 20], (3, 1)), y_ref=[True, 8, 8]),
        lambda m: m.solve_batch([[0, 7.875, 0, True]] * 3),
        lambda m: m.solve(["28", "7.875", "0", "20"]),
        lambda m: m.solve([True, False, False, True]),
        lambda m: m.solve(np.array([28, 7.875, 0, 20], dtype=complex)),
        lambda m: m.solve([28, 7.875, 0, 20], np.full((10, 2), "1")),
        lambda m: m.solve([28, 7.875, 0, 20], y_ref=True),
        lambda m: m.solve([28, 7.875, 0, 20], v_ref=np.complex128(20)),
        lambda m: m.solve([28, 7.875, 0, 20], v_ref=10**400),
        lambda m: m.solve_batch(np.tile([28, 7.875, 0, 20], (3, 1)), y_ref=b"abc"),
        lambda m: m.solve_batch(np.tile([28, 7.875, 0, 20], (3, 1)).astype(bool)),
    ],
)
def test_mpc_inputs_must_be_real_numbers(call):
    with pytest.raises(lanechange_mpc.ConfigError, match="real number"):
        call(Mpc())


def test_mpc_inputs_take_every_kind_of_real_number():
    import decimal
    import fractions

    tv = np.array(paper_problem()["tv_positions"])
    reference = Mpc().solve([28.0, 7.875, 0.0, 20.0], tv, y_ref=7.875, v_ref=20.0).inputs.tolist()
    for state, prediction, v_ref in [
        (np.array([28, 7.875, 0, 20], np.float32), tv.astype(np.float32), np.float32(20)),
        ([np.int64(28), np.float64(7.875), 0, 20], tv.tolist(), np.int64(20)),
        ((28, 7.875, 0, 20), [tuple(p) for p in tv], 20),
        ([decimal.Decimal(28), fractions.Fraction(63, 8), 0, 20], tv.astype(object), np.array(20.0)),
    ]:
        solved = Mpc().solve(state, prediction, y_ref=7.875, v_ref=v_ref)
        np.testing.assert_allclose(solved.inputs, reference, atol=1e-4)  # float32 rounds the positions


def test_an_mpc_config_is_a_preset_name_or_a_dict_whose_bad_fields_are_named_at_construction():
    with pytest.raises(lanechange_mpc.ConfigError, match="preset name or a dict"):
        Mpc([5, 0.1])
    with pytest.raises(lanechange_mpc.ConfigError, match="`dt`: must be a finite number"):
        Mpc({"dt": float("nan")})
    assert Mpc({"horizon": np.int64(12)}).horizon == 12, "NumPy numbers are numbers"
    with pytest.raises(lanechange_mpc.ConfigError, match="horizon"):
        MpcDriver(NumpyConstantVelocity(), mpc={"horizon": 0})
    with pytest.raises(lanechange_mpc.ConfigError, match="bogus"):
        MpcDriver(NumpyConstantVelocity(), mpc={"bogus": 1})
    assert "hedged" in lanechange_mpc.mpc_presets()


def test_a_fallback_plan_reports_how_far_it_violates_the_safety_constraint():
    mpc = Mpc({"solver": {"condensed": {"max_dual_iterations": 1}, "max_iter": 1}})
    mpc.solve([28, 7.875, 0, 20])
    cutting_in = np.column_stack([30.0 + 3.6 * np.arange(1, 11), np.linspace(5.0, 7.875, 10)])
    plan = mpc.solve([28, 7.875, 0, 20], cutting_in)
    assert plan.status.startswith("fallback") and plan.solver_status != "Solved"
    assert plan.safety_slacks.shape == (10,) and plan.max_safety_slack > 0
    assert plan.state_bound_slacks.shape == (10, 3) and math.isnan(plan.objective)
    batch = mpc.solve_batch(np.array([[28, 7.875, 0, 20]] * 2), np.stack([cutting_in] * 2))
    assert batch.safety_slacks.shape == (2, 10) and batch.objective.shape == (2,) and batch.clarabel_stand_ins.shape == (2,)


@pytest.mark.parametrize("duplicate", [copy.deepcopy, copy.copy, lambda m: pickle.loads(pickle.dumps(m))])
def test_a_copied_or_pickled_mpc_continues_bit_for_bit_like_the_original(duplicate):
    tv = np.array(paper_problem()["tv_positions"])
    states = np.tile([28.0, 7.875, 0.0, 20.0], (3, 1)) + [[0, 0, 0, 0], [1, 0, 0, 0], [2, 0, 0, 0]]
    original = Mpc({"safety": {"linearization": "previous_plan"}})
    original.solve([28, 7.875, 0, 20], tv)
    original.solve_batch(states, np.stack([tv] * 3))
    twin, fresh = duplicate(original), Mpc(original.config)
    state_mattered = False
    for k in range(1, 4):
        request = ([28 + 4 * k, 7.875, 0, 20], tv + [4 * k, 0])
        a, b, c = original.solve(*request), twin.solve(*request), fresh.solve(*request)
        assert a.inputs.tolist() == b.inputs.tolist() and a.iterations == b.iterations
        state_mattered |= a.inputs.tolist() != c.inputs.tolist()
        shifted = (states + [4 * k, 0, 0, 0], np.stack([tv + [4 * k, 0]] * 3))
        assert original.solve_batch(*shifted).inputs.tolist() == twin.solve_batch(*shifted).inputs.tolist()
    assert state_mattered, "an MPC without the copied state plans otherwise: the copy carried it"
    assert twin.config == original.config


def test_one_mpc_serves_batches_from_two_threads_one_at_a_time():
    mpc, errors = Mpc(), []
    states = np.tile([28.0, 7.875, 0.0, 20.0], (2048, 1))
    start = threading.Barrier(2)

    def solve():
        start.wait()  # both at once, each batch long enough for the other to arrive while it runs
        try:
            for _ in range(5):
                mpc.solve_batch(states, threads=1)
        except Exception as e:  # noqa: BLE001 - collected for the assertion
            errors.append(e)

    threads = [threading.Thread(target=solve) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_the_built_in_predictors_answer_a_request():
    history = np.column_stack([np.arange(30) * 1.8, np.full(30, 2.625)])
    request = predictors.PredictionRequest(history, heading=0.02, speed=18.0)
    assert request.steps == 10 and request.step_dt_s == 0.2 and request.lanes == (3, 5.25) and request.ego_state is None
    cv = predictors.ConstantVelocity().predict(request)
    expected = [[history[-1, 0] + 0.2 * k * 18 * math.cos(0.02), 2.625 + 0.2 * k * 18 * math.sin(0.02)] for k in range(1, 11)]
    np.testing.assert_allclose(cv, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(NumpyConstantVelocity().predict(request), cv)
    gru = predictors.Gru.shipped()
    one = gru.predict(request)
    batch = gru.predict_batch([request, request])
    assert one.shape == (10, 2) and batch.shape == (2, 10, 2)
    np.testing.assert_allclose(batch[0], one, atol=1e-9)
    assert isinstance(gru, predictors.Predictor) and isinstance(NumpyConstantVelocity(), predictors.Predictor)
    assert pickle.loads(pickle.dumps(gru)).predict(request).tolist() == one.tolist()
    with pytest.raises(lanechange_mpc.ConfigError, match="history_dt_s"):
        gru.predict(predictors.PredictionRequest(history, heading=0.0, speed=18.0, history_dt_s=0.2))


def test_the_shipped_gru_predicts_what_gru_mpc_used():
    # The paper scenario's first EV call: the TV's history is a straight constant-speed drive.
    trajectory = lanechange_mpc.paper_scenario()
    x, y, psi, v = trajectory["tv_states"][0]
    history = np.column_stack([x - v * 0.1 * np.arange(29, -1, -1), np.full(30, y)])
    request = predictors.PredictionRequest(history, heading=psi, speed=v, ego_state=trajectory["ev_states"][0])
    np.testing.assert_allclose(predictors.Gru.shipped().predict(request), trajectory["tv_predictions"][0], rtol=0, atol=1e-12)


def requests_seen(env_kwargs: dict, steps: int = 3) -> list:
    seen = []

    class Recorder(NumpyConstantVelocity):
        def predict(self, request):
            seen.append(request)
            return super().predict(request)

    env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Recorder()), **env_kwargs)
    env.reset(seed=1)
    for _ in range(steps):
        env.step(np.zeros(2))
    return seen


def test_the_request_carries_the_ego_vehicle_state_and_history():
    seen = requests_seen({})
    assert len(seen) == 3
    r = seen[-1]
    assert r.ego_state.shape == (4,) and r.ego_history.shape == (30, 2) and r.history.shape == (30, 2)
    np.testing.assert_array_equal(r.ego_history[-1], r.ego_state[:2])
    assert r.lane_centers.tolist() == [2.625, 7.875, 13.125] and r.true_future is None


def test_a_user_predictor_drives_the_non_agent_vehicle_like_the_built_in_one():
    def run(ev_driver):
        env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=ev_driver)
        out = []
        for episode in range(3):
            env.reset(seed=episode)
            for _ in range(50):
                _, _, terminated, truncated, info = env.step(np.array([0.1, 0.0]))
                out.append((info["ev_state"], info["ev_input"], info["distance_m"]))
                if terminated or truncated:
                    break
        return out

    mine = NumpyConstantVelocity()
    assert run(MpcDriver(mine, name="mine")) == run("cv_mpc")
    assert mine.calls > 100


def test_a_user_predictor_in_the_vector_and_sb3_forms():
    from lanechange_mpc.sb3 import make_vec_env

    actions = np.tile([0.1, 0.0], (3, 1))
    for make in (
        lambda driver: gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", agent="tv", ev_driver=driver),
        lambda driver: make_vec_env(3, agent="tv", ev_driver=driver),
    ):
        mine, builtin = make(MpcDriver(NumpyConstantVelocity())), make("cv_mpc")
        for venv in (mine, builtin):
            if hasattr(venv, "seed"):
                venv.seed(5)
                venv.reset()
            else:
                venv.reset(seed=5)
        for _ in range(12):
            if hasattr(mine, "step_async"):
                a, b = mine.step(actions), builtin.step(actions)
                assert [i.get("ev_input") for i in a[3]] == [i.get("ev_input") for i in b[3]]
            else:
                a, b = mine.step(actions), builtin.step(actions)
                np.testing.assert_array_equal(a[4]["ev_input"], b[4]["ev_input"])
            np.testing.assert_array_equal(a[0], b[0])


def test_mpc_policy_with_a_user_predictor_acts_like_the_built_in_driver():
    env = gym.make("LaneChangeMPC-v0")
    mine, builtin = MpcPolicy(env, predictor=NumpyConstantVelocity()), MpcPolicy(env, "cv_mpc")
    obs, _ = env.reset(seed=4)
    for _ in range(20):
        a, _ = mine.predict(obs)
        b, _ = builtin.predict(obs)
        assert a.tolist() == b.tolist()
        obs, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            break
    # Its episode is the evaluation's, to the last digit (the action maps back to the very input, not
    # through float32 and back); only the driver's own prediction errors are not the agent's record.
    for driver in ("gru_mpc", "cv_mpc"):
        policy = MpcPolicy(env, driver)
        for seed in (1, 2):
            obs, _ = env.reset(options={"scenario_seed": seed})
            terminated = truncated = False
            while not (terminated or truncated):
                obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            evaluated = evaluate_drivers([driver], episodes=1, seed=seed, include_paper=False, progress=False)[0][1][0]
            own = {k: v for k, v in without_timing(env.unwrapped.episode_metrics()).items() if "prediction" not in k}
            assert own == {k: evaluated[k] for k in own}, (driver, seed)
    # A copy taken between the baseline's answer and the step maps it back the same way (the input, in
    # float64, is the one the original applies).
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        action = MpcPolicy(env, "cv_mpc").predict(obs)[0]
        twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
        obs, _, _, _, info = env.step(action)
        for twin in twins:
            assert twin.step(action)[4]["ev_input"] == info["ev_input"]
    with pytest.raises(lanechange_mpc.ConfigError, match="gru_mpc"):
        MpcPolicy(env, "gru")
    meta = gym.make("LaneChangeMPC-v0", action="meta")
    obs, _ = meta.reset(seed=0)
    action, _ = MpcPolicy(meta).predict(obs)
    assert meta.action_space.contains(action) and action == 0
    with pytest.raises(lanechange_mpc.ConfigError, match="meta"):
        MpcPolicy(meta, "cv_mpc")


def test_a_user_predictor_in_the_pettingzoo_form():
    env = lanechange_mpc.parallel_env()
    name = env.add_driver(MpcDriver(NumpyConstantVelocity()))
    obs, _ = env.reset(seed=2)
    for _ in range(10):
        mine = env.baseline_action("ev", name)
        assert mine.tolist() == env.baseline_action("ev", "cv_mpc").tolist()
        obs, *_ = env.step({"ev": mine, "tv": np.zeros(2)})


def test_a_predictor_named_like_a_built_in_gets_a_row_of_its_own_next_to_it():
    kwargs = dict(episodes=1, seed=0, include_paper=False, progress=False)
    rows = evaluate_drivers(["cv_mpc"], predictors={"cv": NumpyConstantVelocity()}, **kwargs)
    assert [name for name, _ in rows] == ["cv_mpc", "user_cv_mpc"]
    assert rows[0][1][0]["min_ellipse_value"] == pytest.approx(rows[1][1][0]["min_ellipse_value"], abs=1e-9)


@pytest.mark.parametrize("preset", ["paper", "defensive"])
def test_the_evaluation_of_a_numpy_cv_predictor_equals_cv_mpc(preset):
    kwargs = dict(episodes=30, seed=0, sim_config={"ev_mpc": preset}, progress=False)
    (builtin,) = evaluate_drivers(["cv_mpc"], **kwargs)
    (mine,) = evaluate_drivers([], predictors={"numpy_cv": NumpyConstantVelocity()}, **kwargs)
    assert mine[0] == "numpy_cv_mpc"
    assert len(builtin[1]) == len(mine[1]) == 31
    for a, b in zip(builtin[1], mine[1]):
        for key, value in a.items():
            if key != "solve_times_us":
                assert_close(b[key], value, key)


def test_a_reactive_tv_on_a_user_predictor_is_evaluated_like_the_built_in_one():
    kwargs = dict(episodes=12, seed=40, progress=False)
    (builtin,) = evaluate_drivers(["gru_mpc"], tv_driver="reactive_mpc", **kwargs)
    (mine,) = evaluate_drivers(["gru_mpc"], tv_driver=MpcDriver(NumpyConstantVelocity(), reactive=True), **kwargs)
    for a, b in zip(builtin[1], mine[1]):
        for key, value in a.items():
            if key != "solve_times_us":
                assert_close(b[key], value, key)


class MisNamed(NumpyConstantVelocity):
    name = 5  # type: ignore[assignment]


@pytest.mark.parametrize(
    "bad, error",
    [
        (dict(episodes=-1), r"`episodes`: must be in 0\.\."),
        (dict(episodes=2.0), r"`episodes` must be an int"),
        (dict(seed=-1), r"`seed`"),
        (dict(seed=2**64 - 1, episodes=2), r"`seed`"),
        (dict(predictors=[NumpyConstantVelocity()]), r"`predictors` must be a dict"),
        (dict(tv_driver=3), r"`tv_driver` must be a driver name or an MpcDriver"),
        (dict(predictors={"": NumpyConstantVelocity()}), r"keys of `predictors` name result rows"),
    ],
)
def test_bad_evaluation_arguments_are_refused_by_name(bad, error):
    with pytest.raises((TypeError, ValueError), match=error):
        evaluate_drivers([], progress=False, **bad)


def test_a_driver_pair_that_cannot_face_each_other_is_refused_before_any_episode_runs():
    class Counting(NumpyConstantVelocity):
        name = "counting"
        calls = 0

        def predict(self, request):
            type(self).calls += 1
            return super().predict(request)

    with pytest.raises(lanechange_mpc.ConfigError, match=r"cannot face each other$"):
        evaluate_drivers([MpcDriver(Counting()), "oracle_mpc"], tv_driver="oracle_mpc", episodes=3, progress=False)
    assert Counting.calls == 0, "the first row's episodes did not run"


def test_a_predictor_name_that_would_name_results_badly_is_refused():
    with pytest.raises(TypeError, match="`name` must be a non-empty str, got int 5"):
        MpcDriver(MisNamed())


def test_the_shipped_gru_as_a_user_predictor_equals_gru_mpc():
    kwargs = dict(episodes=10, seed=100, progress=False)
    (builtin,) = evaluate_drivers(["gru_mpc"], **kwargs)
    (mine,) = evaluate_drivers([], predictors={"shipped": predictors.Gru.shipped()}, **kwargs)
    for a, b in zip(builtin[1], mine[1]):
        assert (a["collision"], a["min_ellipse_value"], a["mean_speed_m_s"]) == (b["collision"], b["min_ellipse_value"], b["mean_speed_m_s"])


def test_the_evaluation_cli_takes_a_predictor_and_writes_every_output(tmp_path):
    out = tmp_path / "eval"
    result = subprocess.run(
        [
            str(REPO / ".venv/bin/python"),
            "-m",
            "lanechange_mpc.evaluate",
            "--episodes",
            "4",
            "--drivers",
            "cv_mpc",
            "--predictor",
            "test_own_predictor:NumpyConstantVelocity",
            "--out",
            str(out),
        ],
        cwd=REPO / "tests/python",
        capture_output=True,
        text=True,
        check=True,
    )
    assert "numpy_cv_mpc" in result.stdout
    assert "numpy_cv_mpc" in (out / "results.csv").read_text()
    episodes = json.loads((out / "episodes.json").read_text())
    assert [name for name, _ in episodes] == ["cv_mpc", "numpy_cv_mpc"] and (out / "distributions.png").exists()
    summaries = evaluate(["cv_mpc"], predictors={"mine": NumpyConstantVelocity()}, episodes=3, progress=False)
    assert [s["driver"] for s in summaries] == ["cv_mpc", "mine_mpc"]


@pytest.mark.parametrize("mode", ["raises", "shape", "steps", "nan", "inf", "huge", "type", "complex", "text"])
def test_a_bad_predictor_gets_a_named_error_and_the_env_stays_usable(mode):
    env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Broken(mode, after=2)))
    env.reset(seed=0)
    env.step(np.zeros(2))
    env.step(np.zeros(2))
    with pytest.raises(DriverError, match=rf"broken_{mode}") as error:
        env.step(np.zeros(2))
    message = str(error.value)
    expected = {
        "raises": "model exploded",
        "shape": r"got shape [\[(]10, 1",
        "steps": r"\(10, 2\).*got shape [\[(]9, 2",
        "nan": r"\[.*NaN\] at row 3; every value must be finite",
        "inf": r"\[inf, .*\] at row 0; every value must be finite",
        "huge": r"\[1e300, .*\] at row 5; every value must be finite and at most 1e9 m",
        "type": "got a str",
        "complex": r"got an array of dtype complex128 \(real numbers needed\)",
        "text": r"got an array of dtype <U\d+ \(real numbers needed\)",
    }[mode]
    assert __import__("re").search(expected, message), message
    if mode == "raises":
        assert isinstance(error.value.__cause__, RuntimeError), "the predictor's own exception, traceback and all"
    env.reset(seed=1)  # usable again: the predictor fails from its third call, every later call too
    with pytest.raises(DriverError):
        env.step(np.zeros(2))
    with pytest.raises(TypeError, match="predict"):
        MpcDriver(object())
    with pytest.raises(TypeError, match="MpcDriver"):
        gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=NumpyConstantVelocity())


def test_state_copies_keep_the_user_predictor_and_say_why_not_when_it_cannot_be_pickled():
    env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(NumpyConstantVelocity()))
    env.reset(seed=7)
    for _ in range(10):
        env.step(np.array([0.3, 0.0]))
    for make_twin in (copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))):
        twin = make_twin(env)
        for _ in range(5):
            a, b = env.step(np.zeros(2)), twin.step(np.zeros(2))
            assert a[0].tolist() == b[0].tolist() and a[4]["ev_input"] == b[4]["ev_input"]

    class Local(NumpyConstantVelocity):  # a class defined in a function cannot be pickled
        pass

    local = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Local()))
    local.reset(seed=0)
    with pytest.raises(TypeError, match="cannot pickle driver .*deepcopy"):
        pickle.dumps(local)
    copy.deepcopy(local).step(np.zeros(2))


def test_a_driver_keyword_for_the_agents_own_vehicle_is_an_error():
    with pytest.raises(lanechange_mpc.ConfigError, match="ev_driver"):
        gym.make("LaneChangeMPC-v0", agent="ev", ev_driver="cv_mpc")
    with pytest.raises(TypeError, match="valid"):
        gym.make("LaneChangeMPC-v0", ev_drivr="cv_mpc")
    # A typo in a driver name is reported in the user's terms, not as a JSON position.
    with pytest.raises(lanechange_mpc.ConfigError, match="`ev_driver`: unknown driver `gru_mcp`; built-in: .*gru_mpc") as error:
        gym.make("LaneChangeMPC-v0", agent="tv", ev_driver="gru_mcp")
    assert "line" not in str(error.value) and "column" not in str(error.value)


class Interrupted:
    """A predictor whose second call raises ``exception`` (what Ctrl-C or ``sys.exit`` inside it would)."""

    name = "interrupted"

    def __init__(self, exception: BaseException) -> None:
        self.exception, self.calls = exception, 0

    def predict(self, request):
        self.calls += 1
        if self.calls == 2:
            raise self.exception
        return NumpyConstantVelocity().predict(request)


@pytest.mark.parametrize("exception", [KeyboardInterrupt(), SystemExit(3)], ids=["KeyboardInterrupt", "SystemExit"])
def test_an_interrupt_inside_a_predictor_stops_the_caller_as_itself(exception):
    single = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Interrupted(exception)))
    vector = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point", agent="tv", ev_driver=MpcDriver(Interrupted(exception))
    )
    for env, action in [(single, np.zeros(2)), (vector, np.zeros((4, 2)))]:
        env.reset(seed=0)
        with pytest.raises(type(exception)):
            for _ in range(3):
                env.step(action)
        env.reset(seed=0)
        env.step(action)  # usable again


class FailsOnceAmongCopies(NumpyConstantVelocity):
    """Raises at the ``at``-th call that it and its copies make together (a count kept on the class, which
    copies share), so one sub-environment of a vector environment fails while the others go on."""

    name = "fails_once"
    calls_by_all = 0

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def predict(self, request: predictors.PredictionRequest) -> np.ndarray:
        type(self).calls_by_all += 1
        if type(self).calls_by_all == self.at:
            raise RuntimeError("model exploded")
        return super().predict(request)


def test_a_vector_step_that_fails_in_one_environment_says_so_and_is_refused_until_reset():
    FailsOnceAmongCopies.calls_by_all = 0
    vector = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point", agent="tv", ev_driver=MpcDriver(FailsOnceAmongCopies(at=6))
    )
    vector.reset(seed=0)
    vector.step(np.zeros((4, 2)))
    with pytest.raises(DriverError, match=r"environment \d.*model exploded.*reset before stepping again") as error:
        vector.step(np.zeros((4, 2)))
    assert isinstance(error.value.__cause__, RuntimeError), "the failed environment's own exception"
    for copy_ in (copy.deepcopy(vector), pickle.loads(pickle.dumps(vector))):
        with pytest.raises(lanechange_mpc.EpisodeStateError, match="failed a step"):
            copy_.step(np.zeros((4, 2)))
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="failed a step that the others took"):
        vector.step(np.zeros((4, 2)))
    vector.reset(seed=0)


def test_a_second_driver_under_a_registered_name_is_refused_and_an_own_oracle_needs_a_driven_vehicle():
    class Still:
        name = "numpy_cv"

        def predict(self, request):
            return np.tile(request.position, (request.steps, 1))

    env = gym.make("LaneChangeMPC-v0").unwrapped
    obs, _ = env.reset(seed=0)
    mine = NumpyConstantVelocity()
    name = env.add_driver(MpcDriver(mine))
    assert env.add_driver(MpcDriver(mine)) == name, "a driver on the same object again is the one registered"
    restored = gym.make("LaneChangeMPC-v0").unwrapped
    restored.set_state(env.get_state())
    for copied in (copy.deepcopy(env), restored):
        assert copied.add_driver(MpcDriver(mine)) == name, "a copy's driver calls a copy of the same object"
    # Another object of the class (a second checkpoint of one model) would be answered by the first one.
    for other in (NumpyConstantVelocity(), Still()):
        with pytest.raises(lanechange_mpc.ConfigError, match="another driver named 'numpy_cv_mpc'"):
            env.add_driver(MpcDriver(other))

    # A policy made on another object of the class acts with that object, under a name of its own.
    class Offset(NumpyConstantVelocity):
        def __init__(self, dy):
            super().__init__()
            self.dy = dy

        def predict(self, request):
            return super().predict(request) + [0.0, self.dy]

    a, b = Offset(0.0), Offset(-5.25)
    pa, pb = MpcPolicy(env, predictor=a), MpcPolicy(env, predictor=b)
    assert (pa.driver, pb.driver, MpcPolicy(env, predictor=b).driver) == ("numpy_cv_mpc_2", "numpy_cv_mpc_3", "numpy_cv_mpc_3")
    lone = gym.make("LaneChangeMPC-v0").unwrapped
    lone_obs, _ = lone.reset(seed=0)
    assert np.array_equal(pb.predict(obs)[0], MpcPolicy(lone, predictor=b).predict(lone_obs)[0]), "b's own answer"
    assert not np.array_equal(pa.predict(obs)[0], pb.predict(obs)[0])
    assert np.array_equal(MpcPolicy(env, name).predict(obs)[0], MpcPolicy(env, predictor=mine).predict(obs)[0]), "asked by its name"
    with pytest.raises(TypeError, match="got the class NumpyConstantVelocity: pass an instance"):
        MpcDriver(NumpyConstantVelocity)
    dropped = NumpyConstantVelocity()
    twin = copy.deepcopy(copy.deepcopy(MpcDriver(dropped)))
    assert twin.copies(dropped) and not twin.copies(mine), "a copy of a copy descends from the first object"
    del dropped
    __import__("gc").collect()
    assert twin._copied_from() is None, "a copy does not keep its caller's object alive"

    class Oracle(NumpyConstantVelocity):
        needs_true_future = True

    with pytest.raises(lanechange_mpc.ConfigError, match="ev_driver.*true future"):
        gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Oracle()))
    with pytest.raises(lanechange_mpc.ConfigError, match="tv_driver.*true future"):
        gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(Oracle(), reactive=True))
    # Facing a driven EV, a reactive TV baseline on an oracle reads the EV's simulated future.
    driven = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver="cv_mpc")
    assert np.isfinite(MpcPolicy(driven, MpcDriver(Oracle(), reactive=True)).predict(driven.reset(seed=0)[0])[0]).all()

    class ReadsTheFuture:
        needs_true_future = True

        def predict(self, request):
            return request.true_future

    players = lanechange_mpc.pettingzoo.parallel_env()
    players.reset(seed=0)
    players.add_driver(MpcDriver(ReadsTheFuture(), name="my_oracle_mpc"))
    players.add_driver(MpcDriver(Oracle(), name="falls_back_mpc"))
    with pytest.raises(DriverError, match="my_oracle_mpc.*got a NoneType.*its request had no true future: the other vehicle has no driver"):
        players.baseline_action("ev", "my_oracle_mpc")
    assert np.isfinite(players.baseline_action("ev", "falls_back_mpc")).all(), "a predictor may fall back without the future"


class SmoothedSpeed:
    """A predictor with state between calls: the TV's speed low-pass filtered over its calls (as a filter or
    a recurrent model keeps one), so its answers depend on every call it has seen."""

    name = "smoothed"

    def __init__(self) -> None:
        self.speed: float | None = None
        self.calls = 0

    def predict(self, request: predictors.PredictionRequest) -> np.ndarray:
        self.calls += 1
        self.speed = request.speed if self.speed is None else 0.5 * (self.speed + request.speed)
        x, y = request.position
        d = np.arange(1, request.steps + 1) * request.step_dt_s * self.speed
        return np.stack([x + d * math.cos(request.heading), y + d * math.sin(request.heading)], axis=1)


class SharedSmoothedSpeed(SmoothedSpeed):
    shared = True


def test_each_sub_environment_drives_with_its_own_copy_of_a_stateful_predictor():
    action, steps = np.array([0.2, 0.0], dtype=np.float32), 12
    mine = SmoothedSpeed()
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(mine))
    vec_obs = [vec.reset(seed=10)[0]]
    for _ in range(steps):
        vec_obs.append(vec.step(np.tile(action, (4, 1)))[0])
    # Sub-environment i is the single environment of seed 10 + i with a predictor of its own.
    for i in (0, 3):
        single = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(SmoothedSpeed()))
        single_obs = [single.reset(seed=10 + i)[0]] + [single.step(action)[0] for _ in range(steps)]
        np.testing.assert_array_equal(np.stack([o[i] for o in vec_obs]), np.stack(single_obs))
    assert mine.calls == steps, "sub-environment 0 calls the object given, the others their copies"
    # Copies of the vector environment continue bit for bit, their predictors' states included.
    twins = [copy.deepcopy(vec), pickle.loads(pickle.dumps(vec))]
    for _ in range(5):
        a = vec.step(np.tile(action, (4, 1)))
        for twin in twins:
            np.testing.assert_array_equal(a[0], twin.step(np.tile(action, (4, 1)))[0])
    assert mine.calls == steps + 5
    # A shared predictor is one object for every sub-environment and copy.
    shared = SharedSmoothedSpeed()
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(shared))
    vec.reset(seed=10)
    vec.step(np.tile(action, (4, 1)))
    copy.deepcopy(vec).step(np.tile(action, (4, 1)))
    assert shared.calls == 8


def without_timing(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if "solve_time" not in k}


def test_an_evaluation_gives_each_episode_a_fresh_copy_of_a_stateful_predictor():
    mine = SmoothedSpeed()
    runs = [[without_timing(row) for row in evaluate([], predictors={"smoothed": mine}, episodes=6, progress=False)] for _ in range(3)]
    assert runs[0] == runs[1] == runs[2], "episodes do not depend on which thread ran them when"
    assert mine.calls == 0, "the object given is copied, not called"
    # Each episode is the one a fresh predictor drives alone: the first seeded episode equals its own
    # one-episode evaluation.
    first = evaluate_drivers([MpcDriver(SmoothedSpeed())], episodes=3, include_paper=False, progress=False)
    alone = evaluate_drivers([MpcDriver(SmoothedSpeed())], episodes=1, include_paper=False, progress=False)
    assert without_timing(first[0][1][0]) == without_timing(alone[0][1][0])


def test_a_predictor_that_cannot_be_deep_copied_is_named_unless_it_is_shared(tmp_path):
    class Logging(NumpyConstantVelocity):
        def __init__(self, log) -> None:
            super().__init__()
            self.log = log

    with open(tmp_path / "log.txt", "w") as log:
        env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(Logging(log), name="logging_mpc"))
        env.reset(seed=0)
        for copy_env in (copy.deepcopy, lambda e: e.unwrapped.get_state()):
            with pytest.raises(TypeError, match="cannot copy driver 'logging_mpc'.*shared = True"):
                copy_env(env)
        with pytest.raises(TypeError, match="cannot copy driver 'numpy_cv_mpc'"):
            gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", agent="tv", ev_driver=MpcDriver(Logging(log)))
        # An evaluation finds out before any episode runs (its episodes copy the predictor).
        with pytest.raises(TypeError, match="cannot copy driver 'logging_mpc'"):
            evaluate(["mpc"], predictors={"logging": Logging(log)}, episodes=2, progress=False)
        shared = Logging(log)
        shared.shared = True
        env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=MpcDriver(shared))
        env.reset(seed=0)
        twin = copy.deepcopy(env)
        env.step(np.zeros(2))
        twin.step(np.zeros(2))
        state = env.unwrapped.get_state()
        env.unwrapped.set_state(state)
        env.step(np.zeros(2))
        assert shared.calls == 3, "copies and restored states of a shared predictor call the one object"


class ResettingSmoothedSpeed(SmoothedSpeed):
    """The filter above with the protocol's optional ``reset()``: it forgets the last episode's speed."""

    def __init__(self) -> None:
        super().__init__()
        self.resets = 0

    def reset(self) -> None:
        self.speed = None
        self.resets += 1


def test_a_predictor_with_reset_starts_every_episode_over_in_every_form():
    action, steps = np.array([0.2, 0.0], dtype=np.float32), 8

    def episode(env, seed=None):
        return np.stack([env.reset(seed=seed)[0]] + [env.step(action)[0] for _ in range(steps)])

    def filtered_speed_after(predictor, seeds):
        env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(predictor))
        episodes = [episode(env, seed) for seed in seeds]
        return episodes[-1], predictor.speed

    mine = ResettingSmoothedSpeed()
    after_another, speed = filtered_speed_after(mine, [3, 9])
    assert mine.resets == 2, "one reset per episode"
    alone, speed_alone = filtered_speed_after(ResettingSmoothedSpeed(), [9])
    np.testing.assert_array_equal(after_another, alone)
    assert speed == speed_alone
    # Without reset() the filter's speed runs on from the episode before (what the hook is for).
    assert filtered_speed_after(SmoothedSpeed(), [3, 9])[1] != speed_alone
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))

    # A copy or a restored state is no new episode: it continues with the snapshot's memory, bit for bit.
    env.reset(seed=9)
    for _ in range(5):
        env.step(action)
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    state = env.unwrapped.get_state()
    restored = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(ResettingSmoothedSpeed()))
    restored.reset(seed=0)  # Gymnasium's order check wants a reset before the first step
    restored.unwrapped.set_state(state)
    twins.append(restored)
    resets = mine.resets
    for _ in range(4):
        obs = env.step(action)[0]
        for twin in twins:
            np.testing.assert_array_equal(obs, twin.step(action)[0])
    assert mine.resets == resets

    # The vector environment's autoreset starts each sub-environment's next episode over, in its own copy.
    class CountingSinceReset(NumpyConstantVelocity):
        log: list[tuple[int, int]] = []  # a class attribute: one log for the object and its deep copies

        def reset(self) -> None:
            self.calls = 0

        def predict(self, request):
            answer = super().predict(request)
            CountingSinceReset.log.append((id(self), self.calls))
            return answer

    vec = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=steps, tv_driver=MpcDriver(CountingSinceReset())
    )
    vec.reset(seed=20)
    for _ in range(2 * steps + 1):  # two episodes and the autoreset step between them
        vec.step(np.tile(action, (2, 1)))
    per_object: dict[int, list[int]] = {}
    for owner, calls in CountingSinceReset.log:
        per_object.setdefault(owner, []).append(calls)
    assert sorted(per_object.values()) == [[*range(1, steps + 1)] * 2] * 2


def test_a_predictor_whose_reset_raises_stops_the_reset_with_the_drivers_name():
    class RefusesReset(NumpyConstantVelocity):
        refuse = True

        def reset(self) -> None:
            if self.refuse:
                raise RuntimeError("no calibration file")

    mine = RefusesReset()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))
    with pytest.raises(DriverError, match=r"numpy_cv_mpc.*reset raised.*no calibration file"):
        env.reset(seed=0)
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="reset"):
        env.step(np.zeros(2))
    mine.refuse = False
    env.reset(seed=0)
    env.step(np.zeros(2))


class ResetFailsOnceAmongCopies(NumpyConstantVelocity):
    """Refuses the ``at``-th reset that it and its copies make together (a count on the class, which copies
    share), so one sub-environment of a vector environment fails to start its episode while the others do."""

    name = "reset_fails_once"
    resets_by_all = 0

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def reset(self) -> None:
        type(self).resets_by_all += 1
        if type(self).resets_by_all == self.at:
            raise RuntimeError("lost its calibration")


@pytest.mark.parametrize("when", ["reset", "autoreset"])
def test_a_vector_reset_that_fails_in_one_environment_says_so_and_is_refused_until_reset(when):
    steps = 2
    ResetFailsOnceAmongCopies.resets_by_all = 0
    vector = gym.make_vec(
        "LaneChangeMPC-v0",
        num_envs=4,
        vectorization_mode="vector_entry_point",
        max_episode_steps=steps,
        agent="tv",
        ev_driver=MpcDriver(ResetFailsOnceAmongCopies(at=3 if when == "reset" else 7)),
    )
    if when == "reset":
        with pytest.raises(DriverError, match=r"environment \d.*lost its calibration.*reset again"):
            vector.reset(seed=0)
    else:
        vector.reset(seed=0)
        for _ in range(steps):
            vector.step(np.zeros((4, 2)))
        with pytest.raises(DriverError, match=r"environment \d.*lost its calibration"):
            vector.step(np.zeros((4, 2)))  # the autoreset step
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="failed a (reset|step) that the others took"):
        vector.step(np.zeros((4, 2)))
    # A reset starts every sub-environment over: they step again as a vector environment never failed.
    fresh = gym.make_vec(
        "LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point", agent="tv", ev_driver=MpcDriver(NumpyConstantVelocity())
    )
    for env in (vector, fresh):
        env.reset(seed=0)
    for _ in range(steps):
        np.testing.assert_array_equal(vector.step(np.zeros((4, 2)))[0], fresh.step(np.zeros((4, 2)))[0])


class LoggedSpeedFilter(ResettingSmoothedSpeed):
    """The resetting filter, logging its calls on the class (shared by its copies) with the object's id."""

    log: list[tuple[str, int]] = []

    def reset(self) -> None:
        super().reset()
        LoggedSpeedFilter.log.append(("reset", id(self)))

    def predict(self, request):
        LoggedSpeedFilter.log.append(("predict", id(self)))
        return super().predict(request)


def test_a_baseline_drivers_predictor_is_reset_before_its_first_prediction_and_at_each_episode():
    LoggedSpeedFilter.log = []
    mine = LoggedSpeedFilter()
    mine.speed = 99.0  # left over from an earlier use
    env = gym.make("LaneChangeMPC-v0")
    obs, _ = env.reset(seed=0)
    policy = MpcPolicy(env, predictor=mine)  # registered mid-episode: its driver starts on first use
    for _ in range(2):
        for _ in range(3):
            obs = env.step(policy.predict(obs)[0])[0]
        obs, _ = env.reset(seed=1)
    assert LoggedSpeedFilter.log == [("reset", id(mine))] + [("predict", id(mine))] * 3 + [("reset", id(mine))] + [("predict", id(mine))] * 3 + [
        ("reset", id(mine))
    ]


def test_an_oracle_looking_ahead_drives_a_copy_of_the_other_drivers_predictor():
    LoggedSpeedFilter.log = []
    mine = LoggedSpeedFilter()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))
    oracle = MpcPolicy(env, "oracle_mpc")
    obs, _ = env.reset(seed=0)
    actions = []
    for _ in range(10):
        actions.append(oracle.predict(obs)[0])
        obs = env.step(actions[-1])[0]
    assert [event for event in LoggedSpeedFilter.log if event[1] == id(mine)] == [("reset", id(mine))] + [("predict", id(mine))] * 10, (
        "the TV's own object answers once per step; the look-ahead's calls go to copies"
    )
    # So the oracle's questions leave the episode as it is: replaying its actions gives the same one.
    replay = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(LoggedSpeedFilter()))
    replayed = replay.reset(seed=0)[0]
    for action in actions:
        replayed = replay.step(action)[0]
    np.testing.assert_array_equal(replayed, obs)


@pytest.mark.parametrize("form", ["single", "vector"])
def test_after_a_failed_reset_copies_work_and_refuse_to_step_until_reset(form):
    ResetFailsOnceAmongCopies.resets_by_all = 0
    envs = 1 if form == "single" else 2
    keywords = dict(agent="tv", ev_driver=MpcDriver(ResetFailsOnceAmongCopies(at=envs + 1)))  # the second reset's first
    env = (
        gym.make("LaneChangeMPC-v0", **keywords)
        if form == "single"
        else gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", **keywords)
    )
    action = np.zeros(2) if form == "single" else np.zeros((2, 2))
    env.reset(seed=0)
    env.step(action)
    with pytest.raises(DriverError, match="lost its calibration"):
        env.reset(seed=1)
    restored = type(env.unwrapped)(**keywords) if form == "single" else None
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    if restored is not None:
        restored.reset(seed=5)
        restored.set_state(env.unwrapped.get_state())
        copies.append(restored)
    for twin in [env, *copies]:
        with pytest.raises(lanechange_mpc.EpisodeStateError, match="reset"):
            twin.step(action)
        twin.reset(seed=1)
        twin.step(action)


def test_a_baseline_drivers_failed_reset_leaves_no_episode_under_way():
    ResetFailsOnceAmongCopies.resets_by_all = 0
    env = gym.make("LaneChangeMPC-v0")
    policy = MpcPolicy(env, predictor=ResetFailsOnceAmongCopies(at=2))
    obs, _ = env.reset(seed=0)
    env.step(policy.predict(obs)[0])  # the driver starts here: reset 1
    with pytest.raises(DriverError, match="lost its calibration"):
        env.reset(seed=1)  # reset 2
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="reset failed"):
        env.step(np.zeros(2))
    obs, _ = env.reset(seed=1)
    env.step(policy.predict(obs)[0])


def test_a_reset_that_is_not_a_plain_method_is_an_error_and_one_set_later_counts():
    class Valued(NumpyConstantVelocity):
        reset = 5

    class Asynchronous(NumpyConstantVelocity):
        async def reset(self) -> None:
            pass

    class Disabled(NumpyConstantVelocity):
        reset = None

    for predictor, message in ((Valued(), "`reset` must be a method taking no arguments, got"), (Asynchronous(), "awaitable")):
        env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(predictor))
        with pytest.raises(DriverError, match=message):
            env.reset(seed=0)
    gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(Disabled())).reset(seed=0)
    later = NumpyConstantVelocity()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(later))
    env.reset(seed=0)
    env.step(np.zeros(2))
    later.reset = lambda: setattr(later, "calls", 0)
    env.reset(seed=0)
    assert later.calls == 0, "a reset set on the object after the environment was built is called"


def test_the_public_submodules_are_reachable_after_a_plain_import():
    code = "import lanechange_mpc; print(lanechange_mpc.env.LaneChangeEnv.__name__, lanechange_mpc.policies.MpcPolicy.__name__)"
    out = subprocess.run([REPO / ".venv/bin/python", "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["LaneChangeEnv", "MpcPolicy"]


def test_mpc_drivers_show_the_predictor_objects_an_environment_and_its_copies_call():
    mine = ResettingSmoothedSpeed()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))
    env.reset(seed=0)
    env.step(np.zeros(2))
    twin = copy.deepcopy(env)
    (driver,) = twin.unwrapped.mpc_drivers
    assert env.unwrapped.mpc_drivers[0].predictor is mine and driver.predictor is not mine
    assert (driver.predictor.speed, driver.predictor.calls) == (mine.speed, mine.calls)
    twin.step(np.zeros(2))
    assert (driver.predictor.calls, mine.calls) == (2, 1)
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(mine))
    objects = [drivers[0].predictor for drivers in vec.unwrapped.mpc_drivers]
    assert objects[0] is mine and len({id(o) for o in objects}) == 3


class BatchedConstantVelocity(BatchedNumpyConstantVelocity):
    """The benchmark's vectorised constant-velocity predictor (shared), counting its calls; ``predict`` is a
    batch of one, so that a batch's rows are its answers to the last bit."""

    def __init__(self) -> None:
        super().__init__()
        self.calls = 0
        self.batches: list[int] = []

    def predict(self, request: predictors.PredictionRequest) -> np.ndarray:
        self.calls += 1
        return BatchedNumpyConstantVelocity.predict_batch(self, [request])[0]

    def predict_batch(self, requests: list[predictors.PredictionRequest]) -> np.ndarray:
        self.batches.append(len(requests))
        return super().predict_batch(requests)


class SharedConstantVelocity(BatchedConstantVelocity):
    """The same predictor asked call by call."""

    predict_batch = None  # type: ignore[assignment]


@pytest.mark.parametrize("form", ["vector", "sb3"])
def test_a_vector_env_asks_a_shared_batch_predictor_once_per_step_and_drives_as_with_single_calls(form):
    from lanechange_mpc.sb3 import make_vec_env

    n, steps = 4, 30

    def run(predictor):
        keywords = dict(tv_driver=MpcDriver(predictor), max_episode_steps=7, info="full")
        if form == "vector":
            env = gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", **keywords)
            record = [env.reset(seed=5)[0]]
            step = env.step
        else:
            env = make_vec_env(n, **keywords)
            env.seed(5)
            record = [env.reset()]

            def step(actions):
                env.step_async(actions)
                return env.step_wait()

        rng = np.random.default_rng(1)
        for _ in range(steps):
            record.extend(np.asarray(part, dtype=np.float64).ravel() for part in step(rng.uniform(-1, 1, (n, 2)))[:3])
        return record, env

    batched = BatchedConstantVelocity()
    with_batches, env = run(batched)
    one_by_one = SharedConstantVelocity()
    with_single_calls, _ = run(one_by_one)
    for a, b in zip(with_batches, with_single_calls):
        np.testing.assert_array_equal(a, b)
    assert batched.calls == 0, "the batch answers every request: predict is never called"
    assert len(batched.batches) == steps and sum(batched.batches) == one_by_one.calls
    if form == "vector":
        assert min(batched.batches) < n, "sub-environments about to autoreset (next step) make no request"
    else:
        assert set(batched.batches) == {n}, "SB3's autoreset is in the same step: every sub-environment asks"
    # Copies batch too, on the one shared object, and continue bit for bit.
    twin = copy.deepcopy(env)
    before = len(batched.batches)
    actions = np.zeros((n, 2))
    if form == "vector":
        np.testing.assert_array_equal(env.step(actions)[0], twin.step(actions)[0])
    else:
        env.step_async(actions)
        twin.step_async(actions)
        np.testing.assert_array_equal(env.step_wait()[0], twin.step_wait()[0])
    assert len(batched.batches) == before + 2 and batched.calls == 0


@pytest.mark.parametrize("mode", ["shape", "nan", "raises"])
def test_a_bad_batch_answer_names_the_driver_and_hands_nothing_over(mode):
    class Bad(BatchedConstantVelocity):
        name = "bad_batch"
        broken = True

        def predict_batch(self, requests):
            answer = super().predict_batch(requests)
            if not self.broken:
                return answer
            if mode == "raises":
                raise RuntimeError("out of memory")
            if mode == "nan":
                answer[1, 2, 0] = np.nan
                return answer
            return answer[:, :-1]

    bad = Bad()
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(bad))
    fresh = gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(BatchedConstantVelocity()))
    for env in (vec, fresh):
        env.reset(seed=2)
    message = {
        "shape": r"shape \(3, 10, 2\).*got shape \[3, 9, 2\]",
        "nan": r"\[NaN, .*\] at request 1, row 2; every value must be finite",
        "raises": "predict_batch raised.*out of memory",
    }[mode]
    with pytest.raises(DriverError, match=rf"bad_batch_mpc.*{message}"):
        vec.step(np.zeros((3, 2)))
    bad.broken = False  # nothing was stepped: the environment goes on as if the failed call never happened
    for _ in range(3):
        np.testing.assert_array_equal(vec.step(np.zeros((3, 2)))[0], fresh.step(np.zeros((3, 2)))[0])


@pytest.mark.parametrize("shared", [True, False])
def test_a_predictor_calling_its_own_environment_from_inside_a_step_gets_an_error_not_a_hang(shared: bool):
    # Unshared, the snapshot copies the predictor, and with it the environment it holds: the error is
    # still the call's, not the predictor's copyability.
    code = f"""
import gymnasium as gym, numpy as np, lanechange_mpc
from lanechange_mpc import MpcDriver

class Peeking:
    shared = {shared}
    env = None
    def predict(self, request):
        self.env.unwrapped.get_state()
        return np.zeros((request.steps, 2))

peeking = Peeking()
env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(peeking))
peeking.env = env
env.reset(seed=0)
try:
    env.step(np.zeros(2))
except lanechange_mpc.DriverError as e:
    print(type(e.__cause__).__name__, e)
"""
    out = subprocess.run([REPO / ".venv/bin/python", "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.startswith("EpisodeStateError ") and "Peeking_mpc driver failed" in out and "in use by another call" in out, out


def test_an_evaluation_error_says_in_which_episode_it_happened():
    with pytest.raises(DriverError, match=r"broken_raises_mpc driver failed.*model exploded.*\(in the episode of seed 7\)"):
        evaluate_drivers([MpcDriver(Broken("raises"))], episodes=1, seed=7, include_paper=False, progress=False)

    class NanAtRequestOne(BatchedConstantVelocity):
        name = "nan_at_one"

        def predict_batch(self, requests):
            answer = super().predict_batch(requests)
            answer[1, 0, 0] = np.nan
            return answer

    # A batch answer names its request by index; the error says which episode each index is.
    with pytest.raises(DriverError, match=r"at request 1, row 0.*at control step 0, the requests in order from: the paper scenario, seeds 3-5"):
        evaluate_drivers([MpcDriver(NanAtRequestOne())], episodes=3, seed=3, progress=False)
    with pytest.raises(DriverError, match=r"\(in the paper scenario\)"):
        evaluate_drivers([MpcDriver(Broken("raises"))], episodes=0, include_paper=True, progress=False)


def test_an_evaluation_refuses_two_rows_of_one_name_before_any_episode():
    first, second = Broken("raises", after=10**9), Broken("raises")  # one name; the second would fail at once
    for drivers, given in (
        (["cv_mpc", "cv_mpc"], None),
        ([], {"a": MpcDriver(first), "b": MpcDriver(second)}),
        ([MpcDriver(first)], {"broken_raises": second}),
    ):
        with pytest.raises(lanechange_mpc.ConfigError, match="two rows are named '(cv_mpc|broken_raises_mpc)'"):
            evaluate_drivers(drivers, episodes=1, predictors=given, progress=False)
    assert first.calls == 0 and second.calls == 0


def test_the_cores_copy_refuses_python_drivers_and_the_forms_copy_them_with_their_predictors():
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(ResettingSmoothedSpeed()))
    env.reset(seed=0)
    with pytest.raises(lanechange_mpc.ConfigError, match="get_state_bytes"):
        env.unwrapped._core.copy()
    assert copy.deepcopy(env).unwrapped.mpc_drivers[0].predictor is not env.unwrapped.mpc_drivers[0].predictor
    vec = gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(ResettingSmoothedSpeed()))
    with pytest.raises(lanechange_mpc.ConfigError, match="get_state_bytes"):
        vec.unwrapped._core.copy()


def test_a_predictor_shared_by_a_driver_and_baselines_starts_once_per_episode_and_never_mid_episode():
    LoggedSpeedFilter.log = []
    mine = LoggedSpeedFilter()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(2))
    env.unwrapped.baseline_action("smoothed_mpc")  # the TV's own driver asked for the EV: the same object
    env.reset(seed=1)
    events = [event for event, owner in LoggedSpeedFilter.log if owner == id(mine)]
    assert events == ["reset", "predict", "predict", "predict", "predict", "reset"]
    # The PettingZoo form: one driver asked for both vehicles starts its object once per episode.
    LoggedSpeedFilter.log = []
    both = LoggedSpeedFilter()
    pz = lanechange_mpc.parallel_env()
    pz.add_driver(MpcDriver(both))
    pz.reset(seed=0)
    pz.baseline_action("ev", "smoothed_mpc")
    pz.baseline_action("tv", "smoothed_mpc")
    pz.reset(seed=1)
    pz.baseline_action("ev", "smoothed_mpc")
    assert [event for event, _ in LoggedSpeedFilter.log] == ["reset", "predict", "predict", "reset", "predict"]


def test_an_oracle_facing_a_predictor_it_cannot_copy_says_so_instead_of_calling_the_original():

    class Locked(NumpyConstantVelocity):
        def __init__(self) -> None:
            super().__init__()
            self.lock = threading.Lock()

    mine = Locked()
    env = gym.make("LaneChangeMPC-v0", tv_driver=MpcDriver(mine))
    oracle = MpcPolicy(env, "oracle_mpc")
    obs, _ = env.reset(seed=0)
    with pytest.raises(DriverError, match=r"simulated ahead.*cannot be deep-copied.*simulated ahead for the ev's oracle_mpc"):
        oracle.predict(obs)
    assert mine.calls == 0
    env.step(np.zeros(2))  # the episode itself goes on
    assert mine.calls == 1


def test_a_reset_with_a_scenario_the_road_refuses_keeps_the_episode_under_way():
    keywords = dict(sim_config={"road": {"lane_count": 1}}, tv_driver="constant_speed")
    env, twin = gym.make("LaneChangeMPC-v0", **keywords), gym.make("LaneChangeMPC-v0", **keywords)
    for e in (env, twin):
        e.reset(seed=0)
        e.step(np.zeros(2))
    with pytest.raises(lanechange_mpc.ConfigError):
        env.reset(options={"scenario": "paper"})  # the paper's scenario needs three lanes
    for _ in range(3):
        np.testing.assert_array_equal(env.step(np.zeros(2))[0], twin.step(np.zeros(2))[0])


def test_batching_follows_the_drivers_of_a_restored_state_and_waits_for_valid_actions():
    class Unshared(BatchedConstantVelocity):
        shared = False

    def vector(predictor):
        return gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(predictor))

    batched = BatchedConstantVelocity()
    env = vector(batched)
    env.reset(seed=0)
    for source in (SharedConstantVelocity(), Unshared()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            other = vector(source)
        other.reset(seed=4)
        other.step(np.zeros((3, 2)))
        env.unwrapped.set_state(other.unwrapped.get_state())
        before = len(batched.batches)
        np.testing.assert_array_equal(env.step(np.zeros((3, 2)))[0], other.step(np.zeros((3, 2)))[0])
        assert len(batched.batches) == before, "the restored drivers' predictors answer, call by call"
    env.unwrapped.set_state(vector(batched).unwrapped.get_state())
    env.reset(seed=0)
    before = len(batched.batches)
    with pytest.raises(lanechange_mpc.InvalidActionError):
        env.step(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    assert len(batched.batches) == before, "no batch is asked for actions that are refused"
    env.step(np.zeros((3, 2)))
    assert len(batched.batches) == before + 1


def test_a_predict_batch_without_shared_gets_a_warning_that_it_is_asked_per_call():
    class Unshared(BatchedConstantVelocity):
        shared = False

    with pytest.warns(UserWarning, match=r"predict_batch but is not `shared = True`"):
        gym.make_vec("LaneChangeMPC-v0", num_envs=2, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(Unshared()))


class RaisingBatch(BatchedConstantVelocity):
    def predict_batch(self, requests):
        raise RuntimeError("out of memory")


def test_an_evaluation_asks_a_shared_batch_predictor_once_per_control_period_with_the_same_results():
    batched, one_by_one = BatchedConstantVelocity(), SharedConstantVelocity()
    results = [evaluate_drivers([MpcDriver(p, name="mine_mpc")], episodes=60, seed=3, progress=False)[0][1] for p in (batched, one_by_one)]
    assert [without_timing(m) for m in results[0]] == [without_timing(m) for m in results[1]]
    assert batched.calls == 0 and sum(batched.batches) == one_by_one.calls
    # The first chunk is the paper scenario and 50 seeds, asked together at its first control period.
    assert batched.batches[0] == 51 and len(batched.batches) <= 2 * 50
    with pytest.raises(DriverError, match=r"bad_mpc driver failed.*predict_batch raised.*out of memory"):
        evaluate_drivers([MpcDriver(RaisingBatch(), name="bad_mpc")], episodes=2, progress=False)
    unshared = BatchedConstantVelocity()
    unshared.shared = False
    with pytest.warns(UserWarning, match="is not `shared = True`"):
        evaluate_drivers([MpcDriver(unshared, name="unshared_mpc")], episodes=1, include_paper=False, progress=False)


class Interrupting(NumpyConstantVelocity):
    """A slow predictor (2 ms a call, like a small network) that interrupts the main thread (as Ctrl-C
    does) at its 20th call of all its copies'."""

    name = "interrupting"
    calls_of_all_copies = [0]
    # The copies run on worker threads: the count and the one interrupt are taken under a lock, or two
    # threads could both step past the 20th call unseen.
    counting = threading.Lock()

    def predict(self, request: predictors.PredictionRequest) -> np.ndarray:
        with self.counting:
            self.calls_of_all_copies[0] += 1
            twentieth = self.calls_of_all_copies[0] == 20
        if twentieth:
            import _thread

            _thread.interrupt_main()
        time.sleep(0.002)
        return super().predict(request)


def test_an_interrupt_stops_an_evaluation_within_a_few_calls_of_its_episodes_under_way():
    Interrupting.calls_of_all_copies[0] = 0
    with pytest.raises(KeyboardInterrupt):
        evaluate([], predictors={"i": Interrupting()}, episodes=49, progress=False)
    # The whole run would make about 2500 calls (50 episodes of up to 50 steps). The interrupt is seen at
    # the main thread's next look for signals, a few predictor calls later, and every episode under way
    # then stops at its next step; an interrupt seen only at the end of a chunk of 50 episodes would
    # come after all of them.
    assert Interrupting.calls_of_all_copies[0] < 20 + 200


def test_an_mpc_shared_by_the_workers_of_an_evaluation_never_hangs_it():
    # A predictor calling one module-level Mpc from the evaluation's worker threads: a worker waiting for
    # a batch it holds further up its own stack would wait forever; it is refused instead.
    code = """
import numpy as np, lanechange_mpc
from lanechange_mpc import Mpc, MpcDriver
from lanechange_mpc.evaluate import evaluate_drivers
SHARED = Mpc()
class UsesTheSharedMpc:
    def predict(self, request):
        SHARED.solve_batch(np.tile([28.0, 7.875, 0.0, 20.0], (64, 1)), threads=1)
        x, y = request.position
        return np.array([[x + request.speed * request.step_dt_s * k, y] for k in range(1, request.steps + 1)])
try:
    evaluate_drivers([], episodes=400, steps=10, predictors={"p": MpcDriver(UsesTheSharedMpc())}, progress=False)
    print("finished")
except lanechange_mpc.DriverError as e:
    print(type(e.__cause__).__name__, e)
"""
    out = subprocess.run([REPO / ".venv/bin/python", "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.startswith("finished") or ("EpisodeStateError" in out and "give each thread" in out), out
