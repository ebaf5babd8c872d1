"""Wall time of `lanechange evaluate` for two or more builds side by side, interleaved round by round
so that every build sees the same host: an A/B of a change to the evaluation's speed.

    .venv/bin/python scripts/time_evaluations.py --build before=/tmp/lc_old --build after=target/release/lanechange \
        --rounds 5 --out results/benchmarks/evaluation_time.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

from lanechange_mpc.bench import host

DRIVER_SETS = {"4 drivers": "gru_mpc,cv_mpc,oracle_mpc,mpc", "oracle_mpc": "oracle_mpc"}


def wall_s(binary: str, drivers: str, episodes: int) -> float:
    start = time.perf_counter()
    subprocess.run([binary, "evaluate", "--episodes", str(episodes), "--drivers", drivers, "--json"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--build", action="append", required=True, metavar="NAME=PATH", help="a lanechange binary (repeatable; the first is the reference)"
    )
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=500, help="seeded episodes, plus the paper scenario")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    builds = dict(b.split("=", 1) for b in args.build)
    times: dict[str, dict[str, list[float]]] = {s: {b: [] for b in builds} for s in DRIVER_SETS}
    for _ in range(args.rounds):
        for name, drivers in DRIVER_SETS.items():
            for build, binary in builds.items():
                times[name][build].append(wall_s(binary, drivers, args.episodes))
    reference = next(iter(builds))
    medians = {s: {b: statistics.median(t) for b, t in by_build.items()} for s, by_build in times.items()}
    result = {
        "command": f"scripts/time_evaluations.py {' '.join('--build ' + b for b in args.build)} --rounds {args.rounds} --episodes {args.episodes}",
        "host": host(),
        "episodes": args.episodes + 1,
        "median_wall_s": medians,
        f"speedup_over_{reference}": {s: {b: m[reference] / v for b, v in m.items()} for s, m in medians.items()},
        "wall_s": times,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["median_wall_s"]), json.dumps(result[f"speedup_over_{reference}"]))


if __name__ == "__main__":
    main()
