"""Baseline evaluation: ``python -m lanechange_mpc.evaluate --episodes N --seed S --out DIR``.

Runs GRU-MPC, constant-velocity MPC, oracle MPC and the MPC without safety constraint as the EV over the
same N seeded randomised scenarios plus the paper scenario (in Rust, in parallel) and writes
``DIR/results.csv``, ``DIR/results.md``, ``DIR/episodes.json`` and per-driver distribution plots. The
metrics are those of ``env::evaluation`` (their columns: docs/cli.md; the results: docs/results.md). ``--predictor
module:Name`` adds the MPC on your own predictor (a class, called without arguments, or an instance;
see :mod:`lanechange_mpc.predictors`) as one more row, ``<name>_mpc``; :func:`evaluate` does the same
from Python with ``predictors={"mine": obj}``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lanechange_mpc import _core
from lanechange_mpc._config import int_argument, integer_argument
from lanechange_mpc._core import DEFAULT_EPISODE_STEPS, MAX_EPISODE_STEPS, MAX_EPISODES
from lanechange_mpc.drivers import MpcDriver, answers_in_batches, copy_predictor, mpc_driver_name, warn_if_batches_go_unused

BASELINES = tuple(_core.baseline_drivers())
CHUNK = 50


def evaluate_drivers(
    drivers: tuple[str, ...] | list[str] = BASELINES,
    episodes: int = 100,
    seed: int = 0,
    steps: int = DEFAULT_EPISODE_STEPS,
    tv_driver: str | MpcDriver = "mpc",
    include_paper: bool = True,
    sim_config: dict[str, Any] | None = None,
    progress: bool = True,
    predictors: dict[str, Any] | None = None,
) -> list[tuple[str, list[dict[str, Any]]]]:
    """Per-episode metrics of each driver over seeds ``seed .. seed + episodes - 1`` (+ the paper scenario).

    :param drivers: built-in EV driver names (and :class:`lanechange_mpc.MpcDriver` values).
    :param tv_driver: the TV's driver in every row: a built-in name, or an :class:`lanechange_mpc.MpcDriver`
        (``MpcDriver(mine, reactive=True)``: a reactive TV on your own predictor), copied per episode as
        the EV's are.
    :param predictors: ``{name: predictor}``: each adds the EV MPC on that predictor as the row
        ``<name>_mpc`` (``user_<name>_mpc`` where that is a built-in driver's; an :class:`lanechange_mpc.MpcDriver`
        value keeps its own name and MPC). Each
        episode drives with a fresh deep copy of the predictor (one that is ``shared`` is called itself),
        so a predictor's state between calls never crosses episodes and the results do not depend on the
        order in which the worker threads ran them; ``predict`` runs on those threads, so thread-local
        settings (``torch.no_grad()`` around the call) do not reach it. A ``shared`` predictor with
        ``predict_batch`` is asked instead once per control period for all the episodes of a chunk, on
        the calling thread (the episodes run in lockstep; docs/own-predictor.md).
    """
    from tqdm import tqdm

    config = None if sim_config is None else json.dumps(sim_config)
    seeds = seed_list(integer_argument("seed", seed), integer_argument("episodes", episodes))
    rows: list[str | MpcDriver] = list(drivers)
    if not isinstance(predictors, (dict, type(None))):
        raise TypeError(f"argument `predictors` must be a dict {{name: predictor}}, got {type(predictors).__name__}")
    for name, predictor in (predictors or {}).items():
        if not isinstance(name, str) or not name:
            raise TypeError(f"the keys of `predictors` name result rows: non-empty strs, got {name!r}")
        rows.append(predictor if isinstance(predictor, MpcDriver) else MpcDriver(predictor, name=mpc_driver_name(name)))
    if isinstance(tv_driver, MpcDriver):
        if any(isinstance(row, MpcDriver) and row.name == tv_driver.name for row in rows):
            raise _core.ConfigError(
                f"invalid argument `tv_driver`: {tv_driver.name!r} is also an EV row; give the TV's MpcDriver a `name` of its own"
            )
        tv_name, tv_specs = tv_driver.name, [tv_driver.spec()]
    elif isinstance(tv_driver, str):
        tv_name, tv_specs = tv_driver, []
    else:
        raise TypeError(f"argument `tv_driver` must be a driver name or an MpcDriver, got {type(tv_driver).__name__}")
    named = [(driver, tv_specs) if isinstance(driver, str) else (driver.name, [driver.spec(), *tv_specs]) for driver in rows]
    names = [name for name, _ in named]
    repeated = next((name for i, name in enumerate(names) if name in names[:i]), None)
    if repeated is not None:
        raise _core.ConfigError(
            f"invalid argument `drivers`/`predictors`: two rows are named {repeated!r}, so the results could not tell them "
            "apart; list a driver once, and give each predictor's driver its own `name`"
        )
    # A shared predictor with predict_batch answers each control period's requests of all the episodes of
    # a chunk in one call (the episodes then run side by side).
    batched = {d.name: d.predictor for d in rows if isinstance(d, MpcDriver) and answers_in_batches(d.predictor)}
    for driver in rows:
        if isinstance(driver, MpcDriver):
            warn_if_batches_go_unused(driver, stacklevel=2)
    # Each predictor is copied once as an episode copies it (a predictor that cannot be copied is named
    # here, before the core meets it), then a call without episodes checks the drivers, counts and
    # pairings alone: all of them before any episode runs, so that a misspelt last driver or one whose
    # predictor cannot be copied does not discard the others' work.
    for driver in [*rows, tv_driver]:
        if isinstance(driver, MpcDriver):
            copy_predictor(driver.predictor, driver.name)
    for name, specs in named:
        _core.evaluate_episodes(name, tv_name, [], steps, False, config, specs)
    results = []
    with tqdm(total=len(rows) * (episodes + int(include_paper)), disable=not progress, unit="episode") as bar:
        for name, specs in named:
            bar.set_description(name)
            metrics: list[dict[str, Any]] = []
            chunks = [seeds[i : i + CHUNK] for i in range(0, len(seeds), CHUNK)] or [[]]
            for k, chunk in enumerate(chunks):
                paper = include_paper and k == 0
                metrics += json.loads(_core.evaluate_episodes(name, tv_name, chunk, steps, paper, config, specs, batched.get(name)))
                bar.update(len(chunk) + int(paper))
            results.append((name, metrics))
    return results


def seed_list(seed: int, episodes: int) -> list[int]:
    """The ``episodes`` seeds from ``seed`` on; a ``ConfigError`` naming the argument if the count is out of
    range or a seed would not be a ``u64``."""
    if not 0 <= episodes <= MAX_EPISODES:
        raise _core.ConfigError(f"invalid argument `episodes`: must be in 0..={MAX_EPISODES}, got {episodes}")
    if not 0 <= seed <= seed + max(episodes, 1) - 1 <= 2**64 - 1:
        raise _core.ConfigError(f"invalid argument `seed`: the {episodes} seeds from {seed} on must be in 0..={2**64 - 1}")
    return list(range(seed, seed + episodes))


def evaluate(
    drivers: tuple[str, ...] | list[str] = BASELINES,
    *,
    predictors: dict[str, Any] | None = None,
    out: Path | str | None = None,
    **kwargs: Any,
) -> list[dict[str, Any]]:
    """:func:`evaluate_drivers` (keyword arguments as there), then the summaries; with ``out`` also the
    files of :func:`write_results` (tables, CSV, ``episodes.json``, plots)."""
    results = evaluate_drivers(drivers, predictors=predictors, **kwargs)
    if out is not None:
        return write_results(results, Path(out))
    _, _, summaries = _core.summarise(json.dumps(results))
    return json.loads(summaries)


def terminal_table(summaries: list[dict[str, Any]]) -> str:
    """The key columns of ``summaries`` as a plain-text table of at most ~120 characters (every column is
    in ``results.md`` / ``results.csv``)."""
    return _core.summaries_terminal(json.dumps(summaries))


def load_predictor(reference: str) -> tuple[str, Any]:
    """``(name, predictor)`` from ``module:Name`` (a class is called without arguments); a ``TypeError`` when
    it names no predictor."""
    from lanechange_mpc.predictors import predictor_name

    module_name, sep, attribute = reference.partition(":")
    if not sep or not module_name or not attribute:
        raise ValueError(f"--predictor needs the form module:Name, got {reference!r}")
    target: Any = importlib.import_module(module_name)
    for part in attribute.split("."):
        target = getattr(target, part)
    predictor = target() if isinstance(target, type) else target
    if not callable(getattr(predictor, "predict", None)):
        raise TypeError(f"{reference} is not a predictor: expected a class or an object with predict(request), got {type(predictor).__name__}")
    return predictor_name(predictor), predictor


def write_results(results: list[tuple[str, list[dict[str, Any]]]], out: Path) -> list[dict[str, Any]]:
    """``results.csv``, ``results.md``, ``episodes.json`` and the distribution plots; returns the summaries."""
    out.mkdir(parents=True, exist_ok=True)
    csv, markdown, summaries = _core.summarise(json.dumps(results))
    (out / "results.csv").write_text(csv)
    (out / "results.md").write_text(markdown)
    (out / "episodes.json").write_text(json.dumps(results))
    plot_distributions(results, out)
    return json.loads(summaries)


def plot_distributions(results: list[tuple[str, list[dict[str, Any]]]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [
        ("min_distance_m", "minimum footprint distance [m]"),
        ("min_ellipse_value", "minimum ellipse value"),
        ("mean_speed_m_s", "mean EV speed [m/s]"),
        ("mean_abs_jerk", "mean |jerk| [m/s^3]"),
    ]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.8))
    names = [d for d, _ in results]
    for ax, (key, label) in zip(axes, keys):
        data = [np.array([e[key] for e in episodes if e[key] is not None and np.isfinite(e[key])]) for _, episodes in results]
        ax.boxplot(data, tick_labels=names, showfliers=True)
        ax.set_title(label, fontsize=10)
        ax.tick_params(axis="x", labelrotation=30)
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(
        prog="python -m lanechange_mpc.evaluate",
        description="Baseline evaluation: EV drivers (and your own predictors) over the same seeded episodes.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--episodes", type=int_argument(0, MAX_EPISODES), default=100, help="seeded episodes (seeds SEED, SEED + 1, ...), plus the paper scenario"
    )
    parser.add_argument("--seed", type=int_argument(0, 2**64 - 1), default=0, help="first seed")
    parser.add_argument(
        "--steps", type=int_argument(1, MAX_EPISODE_STEPS), default=DEFAULT_EPISODE_STEPS, help="control periods per episode (50 = 10 s)"
    )
    parser.add_argument("--drivers", default=",".join(BASELINES), help="comma-separated EV drivers")
    parser.add_argument("--tv-driver", default="mpc", help="TV driver")
    parser.add_argument("--ev-mpc", choices=_core.mpc_presets(), default="paper", help="MPC preset of the EV drivers")
    parser.add_argument(
        "--predictor",
        action="append",
        default=[],
        metavar="MODULE:NAME",
        help="add the EV MPC on this predictor (repeatable; a class or an instance)",
    )
    parser.add_argument("--out", type=Path, default=Path("out/evaluation"), help="output folder")
    args = parser.parse_args(argv)
    try:
        seed_list(args.seed, args.episodes)
    except _core.ConfigError as e:
        parser.error(f"argument --seed: {e}")
    drivers = [d for d in args.drivers.split(",") if d]
    repeated = next((d for i, d in enumerate(drivers) if d in drivers[:i]), None)
    if repeated is not None:
        parser.error(f"argument --drivers: `{repeated}` is listed twice")
    sim_config = {"ev_mpc": args.ev_mpc}
    predictors: dict[str, Any] = {}
    for spec in args.predictor:
        try:
            name, predictor = load_predictor(spec)
        except Exception as e:  # an import of the user's module can fail in any way
            parser.error(f"argument --predictor {spec}: {type(e).__name__}: {e}")
        if name in predictors:
            parser.error(f"argument --predictor {spec}: a predictor named {name!r} is given already; give it another `name`")
        predictors[name] = predictor
    if not drivers and not predictors:
        parser.error("argument --drivers: no driver to evaluate (give --drivers or --predictor)")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"argument --out: cannot create {args.out}: {e.strerror}")
    try:
        results = evaluate_drivers(drivers, args.episodes, args.seed, args.steps, args.tv_driver, sim_config=sim_config, predictors=predictors)
    except _core.ConfigError as e:
        # The core names its config fields; a user of this command gave flags.
        flags = {"`ev_driver`": "--drivers", "`tv_driver`": "--tv-driver", "`seed`": "--seed", "`episodes`": "--episodes"}
        flag = next((f for field, f in flags.items() if field in str(e)), None)
        parser.error(f"argument {flag}: {e}" if flag else str(e))
    except _core.DriverError as e:
        # A driver failing in an episode (a predictor's bad answer) is the run's outcome, not a traceback.
        sys.exit(f"error: {e}")
    summaries = write_results(results, args.out)
    print(terminal_table(summaries))
    print(f"wrote {args.out}/results.csv, results.md (every column), episodes.json, distributions.png")
    return summaries


if __name__ == "__main__":
    main()
