"""Inputs that used to hang or kill the interpreter: each case runs in its own interpreter with a time
limit, and must end with an ordinary ``Exception`` naming the field (never a hang, an abort or pyo3's
``PanicException``)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

CASES = {
    "tiny_integration_step": (
        'gymnasium.make("LaneChangeMPC-v0", sim_config={"integration_step_s": 1e-300})',
        "integration_step_s",
    ),
    "huge_frame": (
        'gymnasium.make("LaneChangeMPC-v0", render_mode="rgb_array", render_width=200000, render_height=100000)',
        "render_width",
    ),
    "frame_side_beyond_u32": (
        'gymnasium.make("LaneChangeMPC-v0", render_mode="rgb_array", render_width=2**31)',
        "render_width",
    ),
    "too_many_vector_envs": (
        'gymnasium.make_vec("LaneChangeMPC-v0", num_envs=10**7, vectorization_mode="vector_entry_point")',
        "num_envs",
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_raises_an_exception_naming_the_field_in_bounded_time(name: str) -> None:
    statement, field = CASES[name]
    program = textwrap.dedent(
        f"""
        import gymnasium, lanechange_mpc
        try:
            env = {statement}
            env.reset(seed=0)
            env.render() if hasattr(env, "render") else None
        except Exception as e:
            print(type(e).__name__, "|", e)
        except BaseException as e:
            print("BASE-EXCEPTION", type(e).__name__, e)
        else:
            print("NO ERROR")
        """
    )
    result = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, f"{name}: interpreter died ({result.returncode}): {result.stderr[-500:]}"
    out = result.stdout.strip()
    assert not out.startswith(("BASE-EXCEPTION", "NO ERROR")), f"{name}: {out}"
    assert field in out, f"{name}: error does not name `{field}`: {out}"


def test_the_limits_are_exported_once_from_the_rust_core() -> None:
    from lanechange_mpc import _core

    assert _core.MAX_RENDER_SIDE == 8192
    assert _core.MAX_NUM_ENVS == 16_384


def test_a_short_fuzz_run_finds_no_hang_crash_panic_or_non_finite_value() -> None:
    """The documented long run is ``python -m lanechange_mpc.fuzz --cases 32000 --steps 100 --seed 100``."""
    from lanechange_mpc import fuzz

    summary = fuzz.fuzz(cases=120, seed=7, steps=40, timeout_s=60.0)
    assert summary["failed"] == 0, summary["failures"]
    assert summary["outcomes"].get("ok", 0) >= 20, "too few cases got past construction to exercise stepping"
    assert summary["outcomes"].get("rejected", 0) >= 20, "too few bad configs to exercise validation"
    assert summary["steps"] > 1000


def test_the_fuzzer_detects_what_it_is_meant_to_catch(monkeypatch) -> None:
    """A harness that cannot fail is a defect: a hang, a dying worker and a PanicException-like error
    are each reported as failures."""
    from lanechange_mpc import fuzz

    case = fuzz.make_case(0, 0, 5)

    def fake_worker(program: str) -> fuzz._Worker:
        worker = fuzz._Worker.__new__(fuzz._Worker)
        worker.process = subprocess.Popen([sys.executable, "-c", program], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        return worker

    dying = fake_worker("import sys; sys.stdin.readline(); sys.exit(3)")
    assert dying.run(case, timeout_s=30)["outcome"] == "crash"
    dying.close()
    silent = fake_worker("import time; time.sleep(60)")
    try:
        assert silent.run(case, timeout_s=0.5)["outcome"] == "hang"
    finally:
        silent.close()

    class Panic(BaseException):
        pass

    def panicking_build(case):
        raise Panic("pyo3_runtime.PanicException")

    monkeypatch.setattr(fuzz, "_build", panicking_build)
    assert fuzz.run_case(case)["outcome"] == "base_exception"


def test_every_exception_of_the_package_pickles_so_subprocess_vector_envs_report_it() -> None:
    import pickle

    import lanechange_mpc

    for error in (
        lanechange_mpc.ConfigError,
        lanechange_mpc.InvalidActionError,
        lanechange_mpc.EpisodeStateError,
        lanechange_mpc.DriverError,
        lanechange_mpc.InternalError,
    ):
        copy = pickle.loads(pickle.dumps(error("why")))
        assert type(copy) is error and str(copy) == "why"
    # A worker's error crosses to the main process, where Gymnasium's async env raises it.
    script = textwrap.dedent(
        """
        import gymnasium, numpy, lanechange_mpc
        if __name__ == "__main__":
            envs = gymnasium.vector.AsyncVectorEnv([lambda: gymnasium.make("LaneChangeMPC-v0") for _ in range(2)])
            envs.reset(seed=0)
            actions = numpy.zeros((2, 2), numpy.float32)
            actions[1, 0] = numpy.nan
            try:
                envs.step(actions)
            except lanechange_mpc.InvalidActionError as e:
                print("raised:", e)
            envs.close(terminate=True)
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert "raised: invalid action for the ev: action must be finite" in done.stdout, done.stderr[-2000:]


def test_errors_of_the_core_config_name_the_keyword_that_set_the_field() -> None:
    import gymnasium as gym

    import lanechange_mpc

    for keywords, name in [
        ({"reward_scale": -1.0}, "`reward_scale`"),
        ({"reward_scale": float("nan")}, "`reward_scale`"),
        # Finite, but its rewards would not be.
        ({"reward_scale": 1e308}, "`reward_scale`"),
        ({"collision_penalty": 1e300}, "`collision_penalty`"),
        # Starts no MPC may be configured for.
        ({"sim_config": {"scenario": {"ev_speed": [1e9, 1e9]}}}, "`sim_config.scenario.ev_speed`"),
        ({"sim_config": {"scenario": {"ev_reference_speed": 1000.0}}}, "`sim_config.scenario.ev_reference_speed`"),
        ({"sim_config": {"ev_mpc": {"horizon": 0}}}, "`sim_config.ev_mpc.horizon`"),
        ({"sim_config": {"ev_mpc": {"horizon": "ten"}}}, "`sim_config.ev_mpc.horizon`"),
    ]:
        with pytest.raises(lanechange_mpc.ConfigError) as error:
            gym.make("LaneChangeMPC-v0", **keywords)
        assert name in str(error.value) and "column" not in str(error.value), error.value
    for bad, kind in [(2.5, TypeError), ("4", TypeError), (True, TypeError), (0, lanechange_mpc.ConfigError), (-1, lanechange_mpc.ConfigError)]:
        with pytest.raises(kind, match="num_envs"):
            gym.make_vec("LaneChangeMPC-v0", num_envs=bad, vectorization_mode="vector_entry_point")
    for bad, kind in [(-1, lanechange_mpc.ConfigError), (2**70, lanechange_mpc.ConfigError), (True, TypeError), ("2", TypeError)]:
        with pytest.raises(kind, match="threads"):
            lanechange_mpc.Mpc().solve_batch([[0.0, 7.875, 0.0, 20.0]], threads=bad)


def test_a_closed_environment_refuses_to_step_and_closes_again() -> None:
    import gymnasium as gym
    import numpy as np

    import lanechange_mpc

    env = gym.make("LaneChangeMPC-v0")
    env.reset(seed=0)
    env.close()
    env.close()
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        env.reset(seed=0)
    pz = lanechange_mpc.parallel_env()
    pz.close()
    with pytest.raises(lanechange_mpc.EpisodeStateError, match="closed"):
        pz.reset(seed=0)


@pytest.mark.parametrize(
    "module, argv, flag",
    [
        ("fuzz", ["--cases", "0"], "--cases"),
        ("fuzz", ["--steps", "-3"], "--steps"),
        ("fuzz", ["--timeout", "nan"], "--timeout"),
        ("fuzz", ["--seed", "-1"], "--seed"),
        ("bench", ["--out", "/proc/no/such.json"], "--out"),
    ],
)
def test_the_python_tools_refuse_bad_arguments_before_any_work(module, argv, flag, capsys) -> None:
    import importlib

    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(f"lanechange_mpc.{module}").main(argv)
    assert exit_.value.code == 2 and f"argument {flag}" in capsys.readouterr().err


@pytest.mark.parametrize("tv_driver, reason", [("bogus", "unknown driver"), ("oracle_mpc", "true future")])
def test_the_rl_comparison_refuses_a_driver_that_cannot_run_before_any_training(tv_driver, reason, tmp_path, capsys) -> None:
    from lanechange_mpc import sb3_compare

    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exit_:
        sb3_compare.main(["--algo", "ppo", "--tv-driver", tv_driver, "--out", str(out)])
    assert exit_.value.code == 2 and reason in capsys.readouterr().err and not out.exists()
