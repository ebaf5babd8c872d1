"""The benchmark script runs and memory stays flat over many episodes."""

from __future__ import annotations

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
