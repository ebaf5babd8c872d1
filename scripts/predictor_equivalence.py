"""The Predictor protocol changes nothing but the predictor: a numpy constant-velocity predictor and the
shipped GRU plugged in from Python give the built-in ``cv_mpc`` and ``gru_mpc`` episodes.

    .venv/bin/python scripts/predictor_equivalence.py --episodes 500 --out results/own_predictor/equivalence.json

For the paper and defensive presets, on seeds 0..N-1 plus the paper scenario and on the held-out seeds
10000..10000+N-1, compares every per-episode metric (solve times excepted: wall clock) and writes the
largest difference and the collision / off-road counts of both rows.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from lanechange_mpc import predictors
from lanechange_mpc.evaluate import evaluate_drivers


class NumpyConstantVelocity:
    name = "numpy_cv"

    def predict(self, request: Any) -> np.ndarray:
        x, y = request.position
        d = np.arange(1, request.steps + 1) * request.step_dt_s * request.speed
        return np.stack([x + d * math.cos(request.heading), y + d * math.sin(request.heading)], axis=1)


def largest_difference(a: Any, b: Any) -> float:
    """The largest absolute difference between the numbers of two nested metric records (NaN = NaN)."""
    if isinstance(a, dict):
        return max((largest_difference(a[k], b[k]) for k in a if k != "solve_times_us"), default=0.0)
    if isinstance(a, list):
        return max((largest_difference(x, y) for x, y in zip(a, b)), default=0.0)
    if a is None or b is None:
        return 0.0 if a is None and b is None else math.inf
    return abs(float(a) - float(b))


def compare(builtin: str, predictor: Any, preset: str, seed: int, episodes: int) -> dict[str, Any]:
    kwargs = dict(episodes=episodes, seed=seed, sim_config={"ev_mpc": preset}, progress=False)
    started = time.perf_counter()
    ((_, reference),) = evaluate_drivers([builtin], **kwargs)
    builtin_s = time.perf_counter() - started
    started = time.perf_counter()
    ((_, mine),) = evaluate_drivers([], predictors={"mine": predictor}, **kwargs)
    protocol_s = time.perf_counter() - started
    count = lambda rows, key: sum(bool(r[key]) for r in rows)  # noqa: E731
    return {
        "builtin": builtin,
        "preset": preset,
        "seeds": f"{seed}..{seed + episodes - 1}",
        "episodes": len(reference),
        "largest_metric_difference": largest_difference(reference, mine),
        "collisions": [count(reference, "collision"), count(mine, "collision")],
        "off_road": [count(reference, "off_road"), count(mine, "off_road")],
        "evaluation_s": [builtin_s, protocol_s],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--out", type=Path, default=Path("results/own_predictor/equivalence.json"))
    args = parser.parse_args()
    rows = []
    for preset in ("paper", "defensive"):
        for seed in (0, 10000):
            rows.append(compare("cv_mpc", NumpyConstantVelocity(), preset, seed, args.episodes))
            rows.append(compare("gru_mpc", predictors.Gru.shipped(), preset, seed, args.episodes))
            print(json.dumps(rows[-2:]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    command = f"{Path(__file__).as_posix()} --episodes {args.episodes} --out {args.out}"
    args.out.write_text(json.dumps({"command": command, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
