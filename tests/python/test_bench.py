"""The benchmark script runs, memory stays flat over many episodes, and the thread pool is pinned as documented."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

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


def _pins_by_default() -> bool:
    """What ``env::threads::pins_by_default`` decides: several allowed CPUs, and no CPU quota below their
    number (Rust's available parallelism counts a cgroup v2 quota, whole CPUs)."""
    cpus = len(os.sched_getaffinity(0))
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()
    except (OSError, ValueError):
        return cpus > 1
    return cpus > 1 and (quota == "max" or max(1, int(quota) // int(period)) >= cpus)


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux's")
def test_the_module_pins_its_pool_one_worker_per_allowed_cpu_unless_told_not_to() -> None:
    cpus = sorted(os.sched_getaffinity(0))
    expected = str(cpus) if _pins_by_default() else "None"
    assert _import_in_a_fresh_process().stdout.strip() == expected
    assert _import_in_a_fresh_process(LANECHANGE_PIN_THREADS="0").stdout.strip() == "None"
    assert _import_in_a_fresh_process(RAYON_NUM_THREADS="1").stdout.strip() == "None"
    refused = _import_in_a_fresh_process(LANECHANGE_PIN_THREADS="on")
    assert refused.returncode != 0
    assert 'ConfigError: environment variable LANECHANGE_PIN_THREADS must be 0 or 1, got "on"' in refused.stderr


def test_every_parallel_entry_point_refuses_an_invalid_pin_setting_with_a_config_error() -> None:
    code = (
        "import numpy as np, gymnasium as gym, lanechange_mpc\n"
        "from lanechange_mpc import _core\n"
        "from lanechange_mpc.evaluate import evaluate_drivers\n"
        "calls = {\n"
        "    'vector env': lambda: gym.make_vec('LaneChangeMPC-v0', num_envs=2, vectorization_mode='vector_entry_point'),\n"
        "    'evaluate': lambda: evaluate_drivers(['mpc'], episodes=2, progress=False),\n"
        "    'solve_batch': lambda: _core.Mpc().solve_batch(np.tile([0.0, 2.625, 0.0, 20.0], (2, 1))),\n"
        "    'predict_batch': lambda: _core.Gru.shipped().predict_batch([_core.PredictionRequest(np.zeros((30, 2)), 0.0, 20.0)] * 4),\n"
        "}\n"
        "for name, call in calls.items():\n"
        "    try:\n"
        "        call()\n"
        "        print(name, 'ran')\n"
        "    except _core.ConfigError as e:\n"
        "        print(name, 'refused:', e)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k != "RAYON_NUM_THREADS"}
    done = subprocess.run(
        [sys.executable, "-c", code], env={**environment, "LANECHANGE_PIN_THREADS": "on"}, capture_output=True, text=True, timeout=300
    )
    lines = done.stdout.strip().splitlines()
    assert [line.split(" refused")[0] for line in lines] == ["vector env", "evaluate", "solve_batch", "predict_batch"], done.stdout + done.stderr
    for line in lines:
        assert line.endswith('refused: environment variable LANECHANGE_PIN_THREADS must be 0 or 1, got "on"'), line


def test_a_process_forked_after_the_import_runs_a_vector_env() -> None:
    """The pool is built at the first parallel work, not at the import: a fork's child has no threads of
    its parent's pool, and must build its own."""
    code = (
        "import multiprocessing as mp, numpy as np, gymnasium as gym, lanechange_mpc\n"
        "def child(q):\n"
        "    v = gym.make_vec('LaneChangeMPC-v0', num_envs=16, vectorization_mode='vector_entry_point')\n"
        "    v.reset(seed=0); v.step(np.zeros((16, 2), dtype=np.float32)); q.put('stepped')\n"
        "if __name__ == '__main__':\n"
        "    q = mp.get_context('fork').Queue(); p = mp.get_context('fork').Process(target=child, args=(q,), daemon=True)\n"
        "    p.start(); print(q.get(timeout=60)); p.join(60)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.strip() == "stepped", done.stderr


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2, reason="pinning needs 2 CPUs")
def test_the_thread_placement_measurement_runs_each_placement_in_its_own_process() -> None:
    if not _pins_by_default():
        pytest.skip("no pinned pool on this machine (a CPU quota)")
    measured = bench.main(["--thread-placement", "--steps", "64", "--rounds", "1"])["thread_placement"]
    assert measured["pinned"]["pinned_cpus"] == sorted(os.sched_getaffinity(0))
    assert measured["free"]["pinned_cpus"] is None
    for row in (measured["pinned"], measured["free"]):
        assert row["vector64_steps_per_s"] > 0 and row["vector64_paused_steps_per_s"] > 0 and row["single_env_steps_per_s"] > 0
    assert measured["vector64_pinned_over_free"] == measured["pinned"]["vector64_steps_per_s"] / measured["free"]["vector64_steps_per_s"]


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity"), reason="CPU affinity is Linux's")
def test_a_vector_env_unpickled_in_a_fresh_process_steps_on_the_pinned_pool() -> None:
    import pickle

    import gymnasium as gym
    import numpy as np

    venv = gym.make_vec("LaneChangeMPC-v0", num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    code = (
        "import pickle, sys, numpy as np, lanechange_mpc\n"
        "from lanechange_mpc import _core\n"
        "venv = pickle.loads(sys.stdin.buffer.read()); venv.step(np.zeros((4, 2), dtype=np.float32))\n"
        "print(_core.pinned_cpus())\n"
    )
    environment = {k: v for k, v in os.environ.items() if k not in ("LANECHANGE_PIN_THREADS", "RAYON_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", code], input=pickle.dumps(venv), env=environment, capture_output=True, timeout=120)
    expected = str(sorted(os.sched_getaffinity(0))) if _pins_by_default() else "None"
    assert done.stdout.decode().strip() == expected, done.stderr.decode()
    venv.step(np.zeros((4, 2), dtype=np.float32))


def test_a_process_forked_after_the_pool_was_built_is_told_so_instead_of_waiting_forever() -> None:
    """A fork copies no thread of its parent's pool: in the child, a vector env that would step on the pool
    is refused with the reason, and one that steps on the calling thread (under 16 environments) runs; so
    does a GRU batch too small to split (under 4), where one that would split is refused."""
    code = (
        "import multiprocessing as mp, numpy as np, gymnasium as gym, lanechange_mpc\n"
        "from lanechange_mpc import _core\n"
        "def child(q):\n"
        "    small = gym.make_vec('LaneChangeMPC-v0', num_envs=8, vectorization_mode='vector_entry_point')\n"
        "    small.reset(seed=0); small.step(np.zeros((8, 2), dtype=np.float32))\n"
        "    request = _core.PredictionRequest(np.zeros((30, 2)), 0.0, 20.0)\n"
        "    assert _core.Gru.shipped().predict_batch([request] * 3).shape == (3, 10, 2)\n"
        "    try:\n"
        "        _core.Gru.shipped().predict_batch([request] * 4)\n"
        "        q.put('predicted 4'); return\n"
        "    except _core.EpisodeStateError:\n"
        "        pass\n"
        "    try:\n"
        "        gym.make_vec('LaneChangeMPC-v0', num_envs=16, vectorization_mode='vector_entry_point')\n"
        "        q.put('built')\n"
        "    except _core.EpisodeStateError as e:\n"
        "        q.put(str(e))\n"
        "if __name__ == '__main__':\n"
        "    v = gym.make_vec('LaneChangeMPC-v0', num_envs=16, vectorization_mode='vector_entry_point')\n"
        "    v.reset(seed=0); v.step(np.zeros((16, 2), dtype=np.float32))\n"
        "    q = mp.get_context('fork').Queue()\n"
        "    p = mp.get_context('fork').Process(target=child, args=(q,), daemon=True)\n"
        "    p.start(); print(q.get(timeout=60)); p.join(60)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.stdout.startswith("this process was forked from process "), done.stdout + done.stderr
    assert 'multiprocessing\'s "spawn" or "forkserver" start new processes' in done.stdout, done.stdout
