"""The benchmark script runs, memory stays flat over many episodes, and the thread pool is pinned as documented."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from lanechange_mpc import bench


def test_bench_reports_every_documented_key(capsys) -> None:
    result = bench.main(["--steps", "64"])
    assert result["single_env_steps_per_s"] > 0
    assert set(result["vector_env_steps_per_s"]) == {"1", "2", "8", "64"}
    assert result["vector64_over_single"] > 0
    assert '"single_env_steps_per_s"' in capsys.readouterr().out


def test_memory_stays_flat_over_many_episodes() -> None:
    m = bench.memory_growth_mb(20_000, num_envs=16)
    # 20k steps = 400 episodes of 50 steps: a per-episode leak of even 10 kB would show up.
    assert m["max_rss_after_mb"] - m["max_rss_before_mb"] < 4.0, m


def _import_in_a_fresh_process(**variables: str) -> subprocess.CompletedProcess[str]:
    environment = {k: v for k, v in os.environ.items() if k not in ("LANECHANGE_PIN_THREADS", "RAYON_NUM_THREADS")}
    code = "from lanechange_mpc import _core; print(_core.pinned_cpus())"
    return subprocess.run([sys.executable, "-c", code], env={**environment, **variables}, capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux's")
def test_the_module_pins_its_pool_one_worker_per_allowed_cpu_unless_told_not_to() -> None:
    cpus = sorted(os.sched_getaffinity(0))
    expected = str(cpus) if len(cpus) > 1 else "None"
    assert _import_in_a_fresh_process().stdout.strip() == expected
    assert _import_in_a_fresh_process(LANECHANGE_PIN_THREADS="0").stdout.strip() == "None"
    assert _import_in_a_fresh_process(RAYON_NUM_THREADS="1").stdout.strip() == "None"
    refused = _import_in_a_fresh_process(LANECHANGE_PIN_THREADS="on")
    assert refused.returncode != 0
    assert 'ConfigError: LANECHANGE_PIN_THREADS must be 0 or 1, got "on"' in refused.stderr


def test_a_process_forked_after_the_import_runs_a_vector_env() -> None:
    """The pool is built at the first parallel work, not at the import: a fork's child has no threads of
    its parent's pool, and must build its own."""
    code = (
        "import multiprocessing as mp, numpy as np, gymnasium as gym, lanechange_mpc\n"
        "def child(q):\n"
        "    v = gym.make_vec('LaneChangeMPC-v0', num_envs=4, vectorization_mode='vector_entry_point')\n"
        "    v.reset(seed=0); v.step(np.zeros((4, 2), dtype=np.float32)); q.put('stepped')\n"
        "if __name__ == '__main__':\n"
        "    q = mp.get_context('fork').Queue(); p = mp.get_context('fork').Process(target=child, args=(q,))\n"
        "    p.start(); print(q.get(timeout=60)); p.join(60)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "stepped", done.stderr


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="pinning needs 2 CPUs")
def test_the_thread_placement_measurement_runs_each_placement_in_its_own_process() -> None:
    measured = bench.main(["--thread-placement", "--steps", "64", "--rounds", "1"])["thread_placement"]
    assert measured["pinned"]["pinned_cpus"] == sorted(os.sched_getaffinity(0))
    assert measured["free"]["pinned_cpus"] is None
    for row in (measured["pinned"], measured["free"]):
        assert row["vector64_steps_per_s"] > 0 and row["vector64_paused_steps_per_s"] > 0 and row["single_env_steps_per_s"] > 0
    assert measured["vector64_pinned_over_free"] == measured["pinned"]["vector64_steps_per_s"] / measured["free"]["vector64_steps_per_s"]
