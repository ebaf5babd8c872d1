"""Environment throughput on this machine: ``python -m lanechange_mpc.bench [--steps N] [--memory-steps N]
[--mpc] [--out FILE]``.

Prints JSON: single-env ``env.step`` steps/s through ``gymnasium.make`` (default config: the agent drives
the EV, the TV runs its MPC), native vector-env steps/s for 1, 2, 8 and 64 environments, and - when
``highway-env`` is installed - HighwayEnv's steps/s in its closest configuration (3 lanes, 1 other
vehicle, continuous actions, 5 Hz policy, 15 Hz simulation) measured in the same run, with the ratios.
``--copies`` adds state copies (``copy.deepcopy``, ``get_state`` + ``set_state``, pickle) at steps 0, 10
and 49 and a rollout planner's time per decision (``state_copies`` key). ``--mpc`` adds the cost of the Python face of the MPC and of your own predictor (``mpc`` key): ``Mpc.solve``
against the same Rust call, ``solve_batch`` of 1024 problems on 1 and 2 threads, the Python-predictor
path per EV call beyond the predictor's own time, and a 501-episode evaluation with a numpy
constant-velocity predictor against the built-in ``cv_mpc``. ``--batched-predictor`` measures instead
(alone, ``batched_predictor`` key) native vector envs of 8 and 64 environments whose TV-MPC runs on a
shared numpy constant-velocity predictor, asked once per sub-environment (``predict``) against once per
step (``predict_batch``), interleaved, and a 501-episode evaluation of the same two. ``--thread-placement``
measures instead (alone, ``thread_placement`` key) the single env and the 64-env native vector env, back
to back and with a 2 ms pause before every vector step, with the thread pool pinned one worker per CPU
and left to the scheduler (child processes, alternating). ``--out`` also writes the JSON to a file.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import lanechange_mpc  # noqa: F401  (registers the environment)
from lanechange_mpc._config import int_argument, writable_path


def timed_random_steps(env: gym.Env, steps: int) -> float:
    """Steps/s of ``env`` driven by uniformly random actions (drawn before timing), resets inside the loop."""
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def timed_vector_steps(venv: Any, steps: int, pause_s: float = 0.0) -> float:
    """Steps/s of a vector env (Gymnasium's or SB3's) driven by uniformly random float32 actions; with
    ``pause_s``, a sleep that long before every step (a policy's forward pass), not counted."""
    num_envs = venv.num_envs
    venv.reset(seed=0) if isinstance(venv, gym.vector.VectorEnv) else venv.reset()
    rng = np.random.default_rng(0)
    batches = [rng.uniform(-1.0, 1.0, size=(num_envs, 2)).astype(np.float32) for _ in range(max(1, steps // num_envs))]
    stepping = 0.0
    for actions in batches:
        if pause_s:
            time.sleep(pause_s)
        start = time.perf_counter()
        venv.step(actions)
        stepping += time.perf_counter() - start
    return len(batches) * num_envs / stepping


def _core_steps_us(env: Any, steps: int) -> float:
    """Microseconds per call of the Rust core's ``step`` under ``env`` (no Python form around it)."""
    core = env.unwrapped._core
    core.reset(0, None)
    action = np.array([0.1, 0.0], dtype=np.float32)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = core.step_one(action)
        if terminated or truncated:
            core.reset(None, None)
    return (time.perf_counter() - start) / steps * 1e6


def throughput(steps: int, rounds: int) -> dict[str, Any]:
    """Steps/s of the single env (``gymnasium.make``), the native vector env (1, 2, 8, 64 envs) and the SB3
    ``VecEnv`` (64 envs), with ``info="full"`` (default) and ``"minimal"``; and ``step_profile``: the
    microseconds of one step at each layer (``gymnasium.make``, the env without Gymnasium's wrappers, the
    Rust core's ``step`` call), default TV and ``tv_driver="constant_speed"``. Every measurement runs once
    per round, the rounds interleaved, and the best round counts, so that the ratios compare the same
    host."""
    from lanechange_mpc.sb3 import make_vec_env

    makers: dict[str, Any] = {}
    for info in ("full", "minimal"):
        makers[f"single_{info}"] = ("single", lambda info=info: gym.make("LaneChangeMPC-v0", info=info))
        for n in (1, 2, 8, 64):
            makers[f"vector{n}_{info}"] = (
                "vector",
                lambda n=n, info=info: gym.make_vec("LaneChangeMPC-v0", num_envs=n, vectorization_mode="vector_entry_point", info=info),
            )
        makers[f"sb3_vec64_{info}"] = ("vector", lambda info=info: make_vec_env(64, info=info))
    profile_envs = {
        tv: {info: gym.make("LaneChangeMPC-v0", tv_driver=tv, info=info) for info in ("full", "minimal")} for tv in ("mpc", "constant_speed")
    }
    best: dict[str, float] = {}
    profile: dict[str, float] = {}
    for _ in range(rounds):
        for key, (kind, make) in makers.items():
            env = make()
            # Vector envs: at least 500 batch steps (shorter runs measure mostly the host's noise).
            rate = timed_random_steps(env, steps) if kind == "single" else timed_vector_steps(env, max(steps, 500 * env.num_envs))
            best[key] = max(best.get(key, 0.0), rate)
        for tv, by_info in profile_envs.items():
            for info, env in by_info.items():
                for layer, us in (
                    ("gymnasium_make", 1e6 / timed_random_steps(env, steps)),
                    ("unwrapped", 1e6 / timed_random_steps(env.unwrapped, steps)),
                    ("core_step", _core_steps_us(env, steps)),
                ):
                    key = f"{tv}_tv_{info}_{layer}_us"
                    profile[key] = min(profile.get(key, math.inf), us)
    for tv in ("mpc", "constant_speed"):
        for info in ("full", "minimal"):
            profile[f"{tv}_tv_{info}_python_side_us"] = profile[f"{tv}_tv_{info}_gymnasium_make_us"] - profile[f"{tv}_tv_{info}_core_step_us"]
    single = best["single_full"]
    return {
        "single_env_steps_per_s": single,
        "single_env_minimal_info_steps_per_s": best["single_minimal"],
        "vector_env_steps_per_s": {str(n): best[f"vector{n}_full"] for n in (1, 2, 8, 64)},
        "vector_env_minimal_info_steps_per_s": {str(n): best[f"vector{n}_minimal"] for n in (1, 2, 8, 64)},
        "sb3_vec_env64_steps_per_s": best["sb3_vec64_full"],
        "sb3_vec_env64_minimal_info_steps_per_s": best["sb3_vec64_minimal"],
        "vector64_over_single": best["vector64_full"] / single,
        "vector64_minimal_over_single": best["vector64_minimal"] / single,
        "step_profile": profile,
    }


#: The pause before every step of the paused vector-env measurement, seconds (as in ``lanechange bench``).
PLACEMENT_PAUSE_S = 0.002


def thread_placement_measurements(steps: int, rounds: int) -> dict[str, Any]:
    """The single env and the 64-env native vector env, back to back and with a pause before every
    step, in child processes whose pool is pinned (``LANECHANGE_PIN_THREADS=1``) or left to the
    scheduler (``0``): the pool is built once per process, so each placement needs its own. The children
    alternate over ``rounds`` (which goes first alternating too) and the best round of each counts. A
    pinned child whose pool could not be pinned (one CPU, a CPU quota) is an error: there would be
    nothing to compare."""
    import os
    import subprocess
    import sys

    inherited = {k: v for k, v in os.environ.items() if k not in ("LANECHANGE_PIN_THREADS", "RAYON_NUM_THREADS")}
    code = f"from lanechange_mpc import bench; bench._placement_child({steps})"
    best: dict[str, dict[str, Any]] = {"pinned": {}, "free": {}}
    placements = [("pinned", "1"), ("free", "0")]
    for round_index in range(rounds):
        for name, flag in placements[:: 1 if round_index % 2 == 0 else -1]:
            child = subprocess.run(
                [sys.executable, "-c", code], env={**inherited, "LANECHANGE_PIN_THREADS": flag}, capture_output=True, text=True, timeout=1800
            )
            if child.returncode != 0:
                raise RuntimeError(f"the {name} child failed:\n{child.stderr}")
            measured = json.loads(child.stdout.strip().splitlines()[-1])
            for key, value in measured.items():
                best[name][key] = max(best[name].get(key, 0.0), value) if isinstance(value, float) else value
    if best["pinned"]["pinned_cpus"] is None:
        raise RuntimeError("the pinned child's pool is not pinned (one CPU, or a CPU quota): nothing to compare")
    for row in best.values():
        row["vector64_over_single"] = row["vector64_steps_per_s"] / row["single_env_steps_per_s"]
    pinned, free = best["pinned"], best["free"]
    return {
        **best,
        "host": host(),
        "steps": steps,
        "rounds": rounds,
        "pause_s": PLACEMENT_PAUSE_S,
        "vector64_pinned_over_free": pinned["vector64_steps_per_s"] / free["vector64_steps_per_s"],
        "vector64_paused_pinned_over_free": pinned["vector64_paused_steps_per_s"] / free["vector64_paused_steps_per_s"],
        "single_env_pinned_over_free": pinned["single_env_steps_per_s"] / free["single_env_steps_per_s"],
    }


def host() -> dict[str, Any]:
    """The CPU a measurement ran on (its model, whether it has AVX-512, the CPUs the process may use), as
    Linux reports it."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"cpu_model": None, "avx512": None, "cores": cores}
    fields = dict(line.split(":", 1) for line in cpuinfo.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    return {"cpu_model": fields.get("model name"), "avx512": "avx512f" in fields.get("flags", "").split(), "cores": cores}


def _placement_child(steps: int) -> None:
    """One child of :func:`thread_placement_measurements`: prints its rates as JSON."""
    from lanechange_mpc import _core

    single = timed_random_steps(gym.make("LaneChangeMPC-v0"), steps)
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=64, vectorization_mode="vector_entry_point")
    vector = timed_vector_steps(venv, max(steps, 500 * 64))
    # Fewer paused steps: each waits PLACEMENT_PAUSE_S first.
    paused = timed_vector_steps(venv, 100 * 64, pause_s=PLACEMENT_PAUSE_S)
    rates = {"single_env_steps_per_s": single, "vector64_steps_per_s": vector, "vector64_paused_steps_per_s": paused}
    print(json.dumps({"pinned_cpus": _core.pinned_cpus(), **rates}))


def highway_env_steps_per_s(steps: int) -> float | None:
    try:
        import highway_env  # noqa: F401
    except ImportError:
        return None
    config = {
        "lanes_count": 3,
        "vehicles_count": 1,
        "action": {"type": "ContinuousAction"},
        "policy_frequency": 5,
        "simulation_frequency": 15,
    }
    return timed_random_steps(gym.make("highway-v0", config=config), steps)


def max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def memory_growth_mb(steps: int, num_envs: int = 64) -> dict[str, float]:
    """Peak RSS before and after ``steps`` vector-env steps (episodes reset automatically)."""
    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", max_episode_steps=50)
    venv.reset(seed=0)
    actions = np.zeros((num_envs, 2))
    for _ in range(200):  # warm up: allocations of the first episodes
        venv.step(actions)
    before = max_rss_mb()
    for _ in range(max(1, steps // num_envs)):
        venv.step(actions)
    return {"steps": float(steps), "max_rss_before_mb": before, "max_rss_after_mb": max_rss_mb()}


class NumpyConstantVelocity:
    """A user predictor in numpy: the constant-velocity formula, term for term as the built-in one."""

    name = "numpy_cv"

    def __init__(self) -> None:
        self._k = np.arange(1.0, 1001.0)

    def predict(self, request: Any) -> np.ndarray:
        x, y = request.position
        d = self._k[: request.steps] * request.step_dt_s * request.speed
        out = np.empty((request.steps, 2))
        out[:, 0] = x + d * math.cos(request.heading)
        out[:, 1] = y + d * math.sin(request.heading)
        return out


class SharedNumpyConstantVelocity(NumpyConstantVelocity):
    """The numpy predictor declared stateless, so one object serves every sub-environment."""

    shared = True


class BatchedNumpyConstantVelocity(SharedNumpyConstantVelocity):
    """The same predictions for a whole batch of requests in one vectorised call."""

    def predict_batch(self, requests: list[Any]) -> np.ndarray:
        steps, dt = requests[0].steps, requests[0].step_dt_s
        position = np.array([r.position for r in requests])
        heading = np.array([r.heading for r in requests])[:, None]
        d = self._k[None, :steps] * dt * np.array([r.speed for r in requests])[:, None]
        return np.stack([position[:, :1] + d * np.cos(heading), position[:, 1:] + d * np.sin(heading)], axis=2)


def batched_predictor_measurements(steps: int, rounds: int) -> dict[str, Any]:
    """Steps/s of native vector envs whose TV-MPC runs on a user predictor asked per sub-environment or
    per step, and seconds of a 501-episode evaluation of its EV-MPC asked per request or per control
    period (see the module docstring), best of ``rounds`` interleaved rounds."""
    from lanechange_mpc import MpcDriver

    out: dict[str, Any] = {}
    for num_envs in (8, 64):
        envs = {
            kind: gym.make_vec("LaneChangeMPC-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", tv_driver=MpcDriver(predictor))
            for kind, predictor in (("per_call", SharedNumpyConstantVelocity()), ("batched", BatchedNumpyConstantVelocity()))
        }
        best = dict.fromkeys(envs, 0.0)
        for _ in range(rounds):
            for kind, env in envs.items():
                best[kind] = max(best[kind], timed_vector_steps(env, steps))
        out[str(num_envs)] = {f"{kind}_steps_per_s": value for kind, value in best.items()}
        out[str(num_envs)]["batched_over_per_call"] = best["batched"] / best["per_call"]
    from lanechange_mpc.evaluate import evaluate_drivers

    def evaluation_s(predictor: Any) -> float:
        start = time.perf_counter()
        evaluate_drivers([MpcDriver(predictor, name="numpy_cv_mpc")], episodes=500, progress=False)
        return time.perf_counter() - start

    per_call, batched = SharedNumpyConstantVelocity(), BatchedNumpyConstantVelocity()
    seconds = {"per_call": float("inf"), "batched": float("inf")}
    for _ in range(rounds):
        seconds["per_call"] = min(seconds["per_call"], evaluation_s(per_call))
        seconds["batched"] = min(seconds["batched"], evaluation_s(batched))
    out["evaluation_501"] = {f"{kind}_s": value for kind, value in seconds.items()}
    out["evaluation_501"]["per_call_over_batched"] = seconds["per_call"] / seconds["batched"]
    return out


def best_of(repeats: int, measure: Any) -> float:
    """The smallest of ``repeats`` measurements (the least disturbed by the rest of the machine)."""
    return min(measure() for _ in range(repeats))


def mpc_measurements(repeats: int = 5) -> dict[str, Any]:
    """The Python face of the MPC and of user predictors (see the module docstring)."""
    from lanechange_mpc import Mpc, MpcDriver, _core
    from lanechange_mpc.evaluate import evaluate_drivers
    from lanechange_mpc.predictors import PredictionRequest

    out: dict[str, Any] = {}
    state = [28.0, 7.875, 0.0, 20.0]
    tv = np.array([[36.0 + 3.6 * k, 2.625] for k in range(1, 11)])
    calls = 20000

    def python_solve_us() -> float:
        mpc = Mpc("paper")
        start = time.perf_counter()
        for _ in range(calls):
            mpc.solve(state, tv, y_ref=7.875, v_ref=20.0)
        return (time.perf_counter() - start) / calls * 1e6

    solves = [(_core._bench_rust_mpc_solve_us("paper", state, tv.tolist(), 7.875, 20.0, calls), python_solve_us()) for _ in range(repeats)]
    rust, python = min(r for r, _ in solves), min(p for _, p in solves)
    out["solve_rust_us"], out["solve_python_us"], out["solve_python_overhead_us"] = rust, python, python - rust

    rng = np.random.default_rng(0)
    b = 1024
    states = np.column_stack([rng.uniform(0, 20, b), rng.uniform(3, 12, b), rng.uniform(-0.05, 0.05, b), rng.uniform(15, 25, b)])
    predictions = np.stack([np.column_stack([s[0] + 8 + 3.6 * np.arange(1, 11), np.full(10, s[1] + rng.uniform(-4, 4))]) for s in states])

    def batch_ms(threads: int) -> float:
        mpc = Mpc("paper")
        mpc.solve_batch(states, predictions, threads=threads)  # warm: the rows' MPCs exist
        start = time.perf_counter()
        for _ in range(10):
            mpc.solve_batch(states, predictions, threads=threads)
        return (time.perf_counter() - start) / 10 * 1e3

    batches = [(batch_ms(1), batch_ms(2)) for _ in range(repeats)]
    one, two = min(a for a, _ in batches), min(b for _, b in batches)
    out["solve_batch_1024_ms"] = {"1": one, "2": two}
    out["solve_batch_speedup_2_over_1"] = one / two

    # The Python-predictor path: the built-in constant-velocity predictor called through the protocol
    # (the same predictions as cv_mpc, so the same QPs) against cv_mpc, interleaved round by round so that
    # both see the same machine; its own Python call is timed on the requests the environment makes.
    from lanechange_mpc.predictors import ConstantVelocity

    trivial = ConstantVelocity()
    envs = {"builtin": _tv_agent_env("cv_mpc"), "protocol": _tv_agent_env(MpcDriver(trivial, name="protocol_cv_mpc"))}
    rounds: dict[str, list[float]] = {key: [] for key in envs}
    for _ in range(4 * repeats):
        for key, env in envs.items():
            rounds[key].append(_tv_agent_steps_us(env, 500))
    history = np.column_stack([np.arange(30) * 1.8, np.full(30, 2.625)])
    request = PredictionRequest(history, heading=0.0, speed=18.0, ego_state=state, ego_history=history)
    predictor_us = best_of(repeats, lambda: _timed_calls(lambda: trivial.predict(request), 20000))
    builtin_step, protocol_step = min(rounds["builtin"]), min(rounds["protocol"])
    out["env_step_cv_mpc_us"], out["env_step_protocol_cv_us"], out["protocol_cv_predict_us"] = builtin_step, protocol_step, predictor_us
    out["python_predictor_overhead_per_call_us"] = protocol_step - builtin_step - predictor_us
    predictor = NumpyConstantVelocity()

    def evaluation_s(**kwargs: Any) -> float:
        start = time.perf_counter()
        evaluate_drivers(episodes=500, progress=False, **kwargs)
        return time.perf_counter() - start

    evaluations = [
        (evaluation_s(drivers=["cv_mpc"]), evaluation_s(drivers=[], predictors={"numpy_cv": predictor})) for _ in range(max(1, repeats // 2))
    ]
    builtin_eval, user_eval = min(b for b, _ in evaluations), min(u for _, u in evaluations)
    out["evaluation_501_cv_mpc_s"], out["evaluation_501_numpy_cv_s"] = builtin_eval, user_eval
    out["evaluation_numpy_cv_over_cv_mpc"] = user_eval / builtin_eval
    return out


def state_copy_measurements(repeats: int = 5) -> dict[str, Any]:
    """Microseconds per ``copy.deepcopy``, ``get_state`` + ``set_state`` and pickle round trip of a single
    env after 0, 10 and 49 steps (continuous and meta-actions), and per decision of a 5-action, 5-step
    rollout planner (meta-actions: copy, roll each action out for 5 steps, pick the best return)."""
    import copy

    out: dict[str, Any] = {}
    for action in ("continuous", "meta"):
        rows: dict[str, dict[str, float]] = {}
        for steps in (0, 10, 49):
            env = gym.make("LaneChangeMPC-v0", action=action)
            env.reset(seed=1)
            for _ in range(steps):
                env.step(0 if action == "meta" else np.zeros(2, dtype=np.float32))
            rows[str(steps)] = _copy_timings(env, repeats)
        out[action] = rows

    env = gym.make("LaneChangeMPC-v0", action="meta")
    env.reset(seed=1)

    def decide() -> int:
        returns = []
        for first in range(5):
            twin = copy.deepcopy(env)
            total = 0.0
            for k in range(5):
                _, reward, terminated, truncated, _ = twin.step(first if k == 0 else 0)
                total += reward
                if terminated or truncated:
                    break
            returns.append(total)
        return int(np.argmax(returns))

    out["rollout_planner_ms_per_decision"] = best_of(repeats, lambda: _timed_calls(decide, 5)) / 1000.0
    return out


def _copy_timings(env: Any, repeats: int) -> dict[str, float]:
    """Microseconds per deepcopy, get/set_state and pickle round trip of ``env``, which is left as it was."""
    import copy
    import pickle

    base = env.unwrapped
    state = base.get_state()
    timings = {
        "deepcopy_us": best_of(repeats, lambda: _timed_calls(lambda: copy.deepcopy(env), 50)),
        "get_set_state_us": best_of(repeats, lambda: _timed_calls(lambda: base.set_state(base.get_state()), 50)),
        "pickle_round_trip_us": best_of(repeats, lambda: _timed_calls(lambda: pickle.loads(pickle.dumps(env)), 20)),
    }
    base.set_state(state)
    return timings


def _tv_agent_env(ev_driver: Any) -> Any:
    env = gym.make("LaneChangeMPC-v0", agent="tv", ev_driver=ev_driver).unwrapped
    env.reset(seed=0)
    return env


def _tv_agent_steps_us(env: Any, steps: int) -> float:
    """Microseconds per step of an env whose agent drives the TV (a mild constant action)."""
    action = np.array([0.4, 0.0])
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return (time.perf_counter() - start) / steps * 1e6


def _timed_calls(call: Any, n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        call()
    return (time.perf_counter() - start) / n * 1e6


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(
        prog="python -m lanechange_mpc.bench",
        description="Environment throughput on this machine, printed as JSON (the module's docstring lists every key).",
    )
    parser.add_argument("--steps", type=int_argument(1, 10**8), default=3000, help="steps per measurement")
    parser.add_argument("--rounds", type=int_argument(1, 1000), default=3, help="interleaved rounds of the throughput measurements (the best counts)")
    parser.add_argument("--memory-steps", type=int_argument(0, 10**9), default=0, help="also measure peak RSS over this many steps (e.g. 1000000)")
    parser.add_argument("--mpc", action="store_true", help="also measure Mpc.solve, solve_batch and the Python-predictor path")
    parser.add_argument("--copies", action="store_true", help="also measure state copies (deepcopy, get/set_state, pickle) and a rollout planner")
    parser.add_argument(
        "--batched-predictor", action="store_true", help="measure only vector envs on a user predictor asked per sub-environment vs per step"
    )
    parser.add_argument(
        "--thread-placement", action="store_true", help="measure only the single and 64-env vector env with the pool pinned and left to the scheduler"
    )
    parser.add_argument("--out", type=writable_path, default=None, help="also write the JSON to this file (checked before the run)")
    args = parser.parse_args(argv)
    if args.thread_placement:
        return _report({"thread_placement": thread_placement_measurements(args.steps, max(1, args.rounds))}, args.out)
    if args.batched_predictor:
        return _report({"batched_predictor": batched_predictor_measurements(args.steps, max(1, args.rounds))}, args.out)
    result = throughput(args.steps, max(1, args.rounds))
    single = result["single_env_steps_per_s"]
    highway = highway_env_steps_per_s(max(100, args.steps // 10))
    result["highway_env_steps_per_s"] = highway
    result["single_over_highway_env"] = None if highway is None else single / highway
    if args.memory_steps:
        result["memory"] = memory_growth_mb(args.memory_steps)
    if args.mpc:
        result["mpc"] = mpc_measurements()
    if args.copies:
        result["state_copies"] = state_copy_measurements()
    return _report(result, args.out)


def _report(result: dict[str, Any], out: Path | None) -> dict[str, Any]:
    """Prints ``result`` as JSON and, with ``out``, writes it there too."""
    text = json.dumps(result, indent=2)
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + "\n")
    return result


if __name__ == "__main__":
    main()
