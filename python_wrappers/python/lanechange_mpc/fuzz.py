"""Fuzzing every environment form: ``python -m lanechange_mpc.fuzz --cases N [--seed S] [--steps K]``.

Each case perturbs a few fields of :func:`lanechange_mpc.default_config` (scaled over twelve orders of
magnitude, negated, zeroed, NaN or infinite) and a few environment arguments, builds one form (single,
native vector, SB3 ``VecEnv`` or PettingZoo), resets it and steps it with random actions (occasionally
NaN or wrongly shaped ones). Cases run in a worker process with a per-case time limit; the parent
replaces a worker that hangs or dies. A case fails if it hangs, kills the interpreter, raises something
that is not an ``Exception`` (pyo3's ``PanicException``), returns a non-finite observation or reward, or
rejects a config with a message that names no field. Some cases drive the EV with an MPC on a user
predictor (:class:`FuzzPredictor`) that answers well or badly (raises, wrong shape or step count, NaN,
infinity, not an array, huge values): a bad answer must end in a ``DriverError`` after which a reset
makes the environment usable again. The summary is printed as JSON; the exit code is 1 if any case failed.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import subprocess
import sys
import time
from typing import Any

import numpy as np

from lanechange_mpc._config import int_argument, positive_float_argument
from lanechange_mpc._core import MAX_EPISODE_STEPS, ConstantVelocity

FORMS = ("single", "vector", "sb3", "pettingzoo")
#: How a fuzzed user predictor answers (``good`` is the constant-velocity prediction).
PREDICTOR_MODES = ("good", "raises", "shape", "steps", "nan", "inf", "not_array", "huge")


class FuzzPredictor:
    """A user predictor answering in ``mode`` (see :data:`PREDICTOR_MODES`) from its ``after``-th call on."""

    def __init__(self, mode: str, after: int) -> None:
        self.mode, self.after, self.calls = mode, after, 0
        self.name = f"fuzz_{mode}"
        self._good = ConstantVelocity()

    def predict(self, request: Any) -> Any:
        self.calls += 1
        good = self._good.predict(request)
        if self.calls <= self.after or self.mode == "good":
            return good
        if self.mode == "raises":
            raise RuntimeError("fuzzed predictor failure")
        if self.mode == "shape":
            return good.T
        if self.mode == "steps":
            return good[: max(0, request.steps - 1 - self.calls % 3)]
        if self.mode == "nan":
            good[-1, 0] = math.nan
        elif self.mode == "inf":
            good[0, 1] = -math.inf
        elif self.mode == "huge":
            good *= 1e300
        else:
            return {"x": good[:, 0]}
        return good


# Failure kinds; everything else is an accepted outcome.
FAILURES = ("hang", "crash", "base_exception", "non_finite", "unnamed_rejection")


def _leaves(value: Any, path: tuple = ()) -> list[tuple]:
    """Paths of every number or bool in a nested config."""
    if isinstance(value, dict):
        return [p for key, v in value.items() for p in _leaves(v, path + (key,))]
    if isinstance(value, list):
        return [p for i, v in enumerate(value) for p in _leaves(v, path + (i,))]
    return [path] if isinstance(value, (int, float)) else []


def _set(config: Any, path: tuple, value: Any) -> None:
    for key in path[:-1]:
        config = config[key]
    config[path[-1]] = value


def _get(config: Any, path: tuple) -> Any:
    for key in path:
        config = config[key]
    return config


def perturbed(value: Any, rng: np.random.Generator) -> Any:
    """A random change of one config value: a scale over 1e-6..1e6 or 0.3..3, a sign flip, zero, NaN or
    infinity."""
    if isinstance(value, bool):
        return not value
    choice = rng.integers(0, 7)
    if choice >= 5:
        mild = value * rng.uniform(0.3, 3.0)
        return int(round(mild)) if isinstance(value, int) else float(mild)
    if choice == 0:
        return float("nan")
    if choice == 1:
        return float(rng.choice([math.inf, -math.inf]))
    if choice == 2:
        return 0 if isinstance(value, int) else 0.0
    if choice == 3:
        return -value
    scaled = value * 10.0 ** rng.uniform(-6, 6) if value else 10.0 ** rng.uniform(-6, 6)
    return int(min(scaled, 2**40)) if isinstance(value, int) else float(scaled)


def make_case(index: int, seed: int, steps: int) -> dict[str, Any]:
    """The ``index``-th case of a run seeded with ``seed``."""
    import lanechange_mpc

    rng = np.random.default_rng([seed, index])
    config = lanechange_mpc.default_config()
    # The MPCs' sampling times are unset (they follow the control period); set to it here, they are
    # perturbed like every other number, and each set one must still agree with the control period.
    for mpc in (config["ev_mpc"], config["tv_mpc"], config["reactive"]["mpc"], config["game"]["tv_mpc"]):
        mpc["dt"] = config["control_period_s"]
    leaves = _leaves(config)
    changes = {}
    for _ in range(int(rng.integers(0, 4))):
        path = leaves[int(rng.integers(0, len(leaves)))]
        value = perturbed(_get(config, path), rng)
        _set(config, path, value)
        changes["sim_config." + ".".join(map(str, path))] = value
    kwargs: dict[str, Any] = {"sim_config": config}
    if rng.random() < 0.3:
        kwargs["observation"] = str(rng.choice(["kinematics", "history", "prediction", "history+prediction", "pixels"]))
    if rng.random() < 0.2:
        kwargs["tv_driver"] = str(rng.choice(lanechange_mpc.driver_names() + ["teleport"]))
    if rng.random() < 0.2:
        kwargs["reward_scale"] = perturbed(0.01, rng)
    if rng.random() < 0.1:
        kwargs["max_episode_steps"] = int(rng.choice([0, 1, 5, 10**9]))
    # The info level and the forms' own keywords come from a second stream, so that the draws above (and
    # the cases of earlier runs with the same seed) stay as they were.
    extra = np.random.default_rng([seed, index, 1])
    if extra.random() < 0.2:
        kwargs["info"] = str(extra.choice(["full", "minimal", "verbose"]))
    if extra.random() < 0.1:
        kwargs["timing_info"] = bool(extra.random() < 0.5)
    if extra.random() < 0.1:
        kwargs["render_hud"] = bool(extra.random() < 0.5)
    changes.update({key: value for key, value in kwargs.items() if key != "sim_config"})
    form = FORMS[index % len(FORMS)]
    case = {"index": index, "form": form, "changes": changes, "kwargs": kwargs, "steps": steps, "seed": int(rng.integers(0, 2**31))}
    if form != "pettingzoo" and rng.random() < 0.2:
        case["predictor"] = {"mode": str(rng.choice(PREDICTOR_MODES)), "after": int(rng.integers(0, 20))}
        changes["predictor"] = case["predictor"]
    return case


def _finite(value: Any) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    return bool(np.all(np.isfinite(np.asarray(value, dtype=np.float64))))


def _build(case: dict[str, Any]) -> Any:
    import gymnasium as gym

    import lanechange_mpc

    kwargs = dict(case["kwargs"])
    form = case["form"]
    if "predictor" in case:  # the agent drives the TV; the EV's MPC runs on the fuzzed predictor
        kwargs.pop("tv_driver", None)
        kwargs.update(agent="tv", ev_driver=lanechange_mpc.MpcDriver(FuzzPredictor(**case["predictor"])))
    if form == "single":
        if "max_episode_steps" in kwargs:
            # `gymnasium.make` keeps this keyword for its own TimeLimit; the environment's is the constructor's.
            from lanechange_mpc.env import LaneChangeEnv

            return LaneChangeEnv(**kwargs)
        return gym.make("LaneChangeMPC-v0", **kwargs)
    if form == "vector":
        return gym.make_vec("LaneChangeMPC-v0", num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    if form == "sb3":
        from lanechange_mpc.sb3 import make_vec_env

        return make_vec_env(3, **kwargs)
    kwargs.pop("tv_driver", None)  # both vehicles are agents
    return lanechange_mpc.parallel_env(**kwargs)


def _random_action(form: str, rng: np.random.Generator) -> Any:
    bad = rng.random()
    shape = (3, 2) if form in ("vector", "sb3") else (2,)
    if bad < 0.03:
        return np.full(shape, np.nan)
    if bad < 0.05:
        return np.zeros((5,))
    action = rng.uniform(-1.2, 1.2, shape).astype(np.float32)
    return {"ev": action, "tv": rng.uniform(-1, 1, 2).astype(np.float32)} if form == "pettingzoo" else action


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    """Runs one case in this process; returns its outcome and the steps taken."""
    import lanechange_mpc

    rng = np.random.default_rng(case["seed"])
    steps = 0
    try:
        env = _build(case)
    except lanechange_mpc.ConfigError as e:
        return {"outcome": "rejected" if "`" in str(e) else "unnamed_rejection", "steps": 0, "message": str(e)[:300]}
    except (ValueError, TypeError) as e:
        return {"outcome": "rejected", "steps": 0, "message": str(e)[:300]}
    except Exception as e:  # noqa: BLE001 - any ordinary exception is an accepted, reported outcome
        return {"outcome": "error", "steps": 0, "message": f"{type(e).__name__}: {e}"[:300]}
    except BaseException as e:  # noqa: BLE001 - what this harness exists to catch
        return {"outcome": "base_exception", "steps": 0, "message": f"{type(e).__name__}: {e}"[:300]}
    form = case["form"]
    try:
        if form == "sb3":
            env.seed(case["seed"])
            obs = env.reset()
        elif form == "pettingzoo":
            obs, _ = env.reset(seed=case["seed"])
        else:
            obs, _ = env.reset(seed=case["seed"])
        if not _finite(obs):
            return {"outcome": "non_finite", "steps": 0, "message": "reset observation"}
        for _ in range(case["steps"]):
            action = _random_action(form, rng)
            try:
                if form == "sb3":
                    obs, reward, _, _ = env.step(action)
                elif form == "pettingzoo":
                    if not env.agents:
                        obs, _ = env.reset()
                        continue
                    obs, reward, _, _, _ = env.step(action)
                else:
                    obs, reward, terminated, truncated, _ = env.step(action)
                    if form == "single" and (terminated or truncated):
                        obs, _ = env.reset()
            except lanechange_mpc.InvalidActionError:
                continue
            except lanechange_mpc.DriverError:
                if "predictor" not in case:
                    raise
                # A bad prediction ends the step with a named error; a reset makes the env usable again.
                obs = env.reset() if form == "sb3" else env.reset(seed=case["seed"])[0]
                continue
            steps += 1
            if not (_finite(obs) and _finite(reward)):
                return {"outcome": "non_finite", "steps": steps, "message": "step observation or reward"}
        return {"outcome": "ok", "steps": steps}
    except Exception as e:  # noqa: BLE001
        return {"outcome": "error", "steps": steps, "message": f"{type(e).__name__}: {e}"[:300]}
    except BaseException as e:  # noqa: BLE001
        return {"outcome": "base_exception", "steps": steps, "message": f"{type(e).__name__}: {e}"[:300]}


def worker() -> None:
    """Reads cases (JSON lines) from stdin, writes outcomes (JSON lines) to stdout."""
    for line in sys.stdin:
        result = run_case(json.loads(line))
        sys.stdout.write(json.dumps(result) + "\n")
        sys.stdout.flush()


class _Worker:
    def __init__(self) -> None:
        env = dict(os.environ, RAYON_NUM_THREADS="1", PYTHONWARNINGS="ignore")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "lanechange_mpc.fuzz", "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            env=env,
        )

    def run(self, case: dict[str, Any], timeout_s: float) -> dict[str, Any]:
        assert self.process.stdin and self.process.stdout
        try:
            self.process.stdin.write(json.dumps(case) + "\n")
            self.process.stdin.flush()
        except BrokenPipeError:
            return {"outcome": "crash", "steps": 0, "message": f"worker exit code {self.process.wait()}"}
        ready, _, _ = select.select([self.process.stdout], [], [], timeout_s)
        if not ready:
            self.process.kill()
            return {"outcome": "hang", "steps": 0}
        line = self.process.stdout.readline()
        if not line:
            return {"outcome": "crash", "steps": 0, "message": f"worker exit code {self.process.wait()}"}
        return json.loads(line)

    def alive(self) -> bool:
        return self.process.poll() is None

    def close(self) -> None:
        if self.alive():
            self.process.kill()
        self.process.wait()
        for pipe in (self.process.stdin, self.process.stdout):
            if pipe:
                pipe.close()


def fuzz(cases: int, seed: int = 0, steps: int = 30, timeout_s: float = 60.0) -> dict[str, Any]:
    """Runs ``cases`` cases; returns the summary (counts per outcome, steps, the failing cases)."""
    started = time.perf_counter()
    counts: dict[str, int] = {}
    failures = []
    errors: list[dict[str, Any]] = []  # ordinary exceptions after construction: accepted, but shown
    total_steps = 0
    current = _Worker()
    try:
        for index in range(cases):
            case = make_case(index, seed, steps)
            # The first case of a worker also pays for its imports.
            result = current.run(case, timeout_s)
            counts[result["outcome"]] = counts.get(result["outcome"], 0) + 1
            total_steps += result["steps"]
            if result["outcome"] == "error" and len(errors) < 10:
                errors.append({"index": index, "form": case["form"], "message": result.get("message", "")})
            if result["outcome"] in FAILURES:
                # The case is reproducible from (index, seed, steps); its changes say what was fuzzed.
                failures.append({"index": index, "form": case["form"], "changes": case["changes"], **result})
            if not current.alive():
                current.close()
                current = _Worker()
    finally:
        current.close()
    return {
        "cases": cases,
        "seed": seed,
        "steps": total_steps,
        "outcomes": counts,
        "failures": failures[:20],
        "errors": errors,
        "failed": len(failures),
        "wall_time_s": round(time.perf_counter() - started, 1),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(prog="python -m lanechange_mpc.fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int_argument(1, 10**7), default=200, help="fuzzed environments")
    parser.add_argument("--seed", type=int_argument(0, 2**63 - 1), default=0, help="seed of the first case")
    parser.add_argument("--steps", type=int_argument(1, MAX_EPISODE_STEPS), default=30, help="steps per case")
    parser.add_argument("--timeout", type=positive_float_argument, default=60.0, help="time limit per case, seconds")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        worker()
        return {}
    summary = fuzz(args.cases, args.seed, args.steps, args.timeout)
    summary["command"] = f"python -m lanechange_mpc.fuzz --cases {args.cases} --seed {args.seed} --steps {args.steps} --timeout {args.timeout:g}"
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    sys.exit(1 if main().get("failed") else 0)
