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
