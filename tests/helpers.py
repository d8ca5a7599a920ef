"""Helpers shared by the test modules."""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

if TYPE_CHECKING:
    from click.testing import Result


def run(
    *args: object,
    input: str | bytes | None = None,
    env: dict[str, str | None] | None = None,
    catch_exceptions: bool = False,
) -> Result:
    """``tdofdi ARGS`` in this process, through click's ``CliRunner``: the result's exit
    code, stdout and stderr. ``input`` is the command's stdin, ``env`` its extra environment;
    an exception the command does not turn into an exit code is raised here unless
    ``catch_exceptions`` (then it is the result's ``exception``, exit code 1)."""
    from click.testing import CliRunner

    from tdofdi_cli.cli.main import cli

    return CliRunner().invoke(
        cli, [str(a) for a in args], input=input, env=env, catch_exceptions=catch_exceptions
    )


def jsonl(text: str) -> list[Any]:
    """The records of JSON Lines text, one a line."""
    return [json.loads(line) for line in text.splitlines()]


def png_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of the PNG image at ``path``; fails if the file is no PNG."""
    with open(path, "rb") as fh:
        head = fh.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", head[16:24])


def random_trajectory(
    rng: np.random.Generator, duration: tuple[float, float] = (1.2, 4.0)
) -> dict[str, Any]:
    """A quintic move of the PUMA 560 around the paper's start: other start, amplitudes,
    signs, durations (s, drawn from ``duration``); the simulator's ``q0``, ``dq`` and
    ``duration``."""
    from tdofdi_cli.simulate import PAPER_DQ, PAPER_Q0

    q0 = np.array(PAPER_Q0) + rng.uniform(-0.4, 0.4, 6)
    dq = np.array(PAPER_DQ) * rng.uniform(0.4, 1.2, 6) * rng.choice([-1.0, 1.0], 6)
    dq[3] = rng.uniform(-0.6, 0.6)  # the paper leaves joint 4 still; these runs move it
    return {"q0": tuple(q0), "dq": tuple(dq), "duration": float(rng.uniform(*duration))}


def slow_unless(quick: tuple[str, ...], cases: list[str]) -> list[Any]:
    """``cases`` as parameters of a sweep, those not in ``quick`` marked slow (run with
    ``-m slow``, as CI does)."""
    return [c if c in quick else pytest.param(c, marks=pytest.mark.slow) for c in cases]


def repeated_log(source: str | Path, seconds: int, path: Path) -> Path:
    """A CSV log of ``seconds`` s at ``path``: the 1 kHz one-second log ``source`` over and
    over, its time running on (long enough that a command is still at work when a test
    kills or signals it)."""
    lines = Path(source).read_text().splitlines()
    header, rows = lines[0], lines[1:]
    out = [header]
    for rep in range(seconds):
        for row in rows:
            t, rest = row.split(",", 1)
            out.append(f"{float(t) + rep * len(rows) * 1e-3:.6f},{rest}")
    path.write_text("\n".join(out) + "\n")
    return path


def processes(field: int, value: int) -> list[tuple[int, str]]:
    """(pid, /proc/PID/stat line) of every process (running or defunct) whose stat field
    ``field`` after the command name is ``value``: 1 its parent, 3 its session."""
    out = []
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text() if d.name.isdigit() else ""
        except OSError:
            continue
        if stat and int(stat.rsplit(")", 1)[1].split()[field]) == value:
            out.append((int(d.name), stat))
    return sorted(out)
