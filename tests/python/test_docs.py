"""The documentation cannot rot: every Python block in the README and ``docs/`` runs, every
``lanechange`` subcommand and ``python -m lanechange_mpc.<module>`` command they quote exists and accepts
the flags it is quoted with (checked against its ``--help``), and every file or folder they link exists.
The commands themselves are run by the scripts (``run.sh``, ``rl_runs.sh``, ``paper_figures.sh``) and by
the tests of each command."""

from __future__ import annotations

import functools
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
CLI = REPO / "target" / "release" / "lanechange"


def blocks(page: Path, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", page.read_text(), flags=re.S)


@functools.cache
def subcommands() -> list[str]:
    """The CLI's subcommands, as its ``--help`` lists them (so that a new one is checked too)."""
    help_text = subprocess.run([str(CLI), "--help"], capture_output=True, text=True, check=True, timeout=60).stdout
    listed = help_text.split("Commands:")[1].split("Options:")[0]
    return [line.split()[0] for line in listed.splitlines() if line.strip() and line.split()[0] != "help"]


def quoted_commands(page: Path) -> list[list[str]]:
    """Commands in code blocks and inline code: ``target/release/lanechange ...`` and ``python -m lanechange_mpc...``."""
    text = page.read_text()
    candidates = [line for block in blocks(page, "bash") for line in block.splitlines()]
    candidates += re.findall(r"`([^`\n]*(?:lanechange [a-z]|-m lanechange_mpc\.)[^`\n]*)`", text)
    commands = []
    for line in candidates:
        line = line.split("#")[0].strip()
        match = re.search(
            rf"(?:target/release/)?(lanechange\s+(?:{'|'.join(map(re.escape, subcommands()))})(?![\w-]).*|python -m lanechange_mpc\.\S+.*)",
            line,
        )
        if not match:
            continue
        try:
            words = shlex.split(match.group(1).replace("|", " ").replace("[", " ").replace("]", " "))
        except ValueError:
            continue
        commands.append(["target/release/lanechange", *words[1:]] if words[0] == "lanechange" else words)
    return commands


def flags_of(help_text: str) -> set[str]:
    return set(re.findall(r"(--[a-z][a-z0-9-]*)", help_text))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_python_blocks_run(page: Path, tmp_path: Path) -> None:
    for code in blocks(page, "python"):
        subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_quoted_commands_exist_with_their_flags(page: Path) -> None:
    for command in quoted_commands(page):
        if command[0] == "target/release/lanechange":
            sub = command[1] if len(command) > 1 and not command[1].startswith("-") else None
            args = [str(CLI)] + ([sub] if sub else []) + ["--help"]
        else:
            module = command[2]
            args = [sys.executable, "-m", module, "--help"]
        result = subprocess.run(args, capture_output=True, text=True, cwd=REPO, timeout=120)
        assert result.returncode == 0, f"{page.name}: `{' '.join(command)}`: {result.stderr[-300:]}"
        unknown = {f for f in command if f.startswith("--")} - flags_of(result.stdout)
        assert not unknown, f"{page.name}: `{' '.join(command)}` uses flags its --help does not list: {unknown}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_linked_files_exist(page: Path) -> None:
    for target in re.findall(r"\]\(([^)#:]+)\)", page.read_text()):
        assert (page.parent / target).exists(), f"{page.name} links to a missing {target}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_quoted_scripts_exist(page: Path) -> None:
    for script in re.findall(r"bash (scripts/[\w-]+\.sh)", page.read_text()):
        assert (REPO / script).is_file(), f"{page.name} quotes a missing {script}"


def test_the_documented_info_keys_are_the_infos_keys() -> None:
    import gymnasium as gym
    import numpy as np

    from lanechange_mpc.env import LaneChangeEnv

    env = gym.make("LaneChangeMPC-v0")
    _, reset_info = env.reset(seed=0)
    step_info = env.step(np.zeros(2, np.float32))[4]
    keys = {*reset_info, *step_info, *step_info["tv_mpc"]}
    bullet = (REPO / "docs" / "environment.md").read_text().split("- **info**:")[1].split("\n- ")[0]
    undocumented = {key for key in keys if f"`{key}`" not in bullet}
    assert not undocumented, f"docs/environment.md's info bullet lacks {undocumented}"
    docstring = LaneChangeEnv.__doc__ or ""
    assert not {key for key in keys if f"``{key}``" not in docstring}, "the env's docstring lacks info keys"
