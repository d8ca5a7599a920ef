"""Benchmark logs: smooth 6- or 7-joint motions whose torques follow the nominal model, made
from arrays (fast for any length) and written with tdofdi's own log writers."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.synthetic import synthetic_log, with_torque_pulses  # noqa: E402

__all__ = ["bench_model", "synthetic_log", "with_torque_pulses", "write"]

PANDA_URDF = Path(__file__).resolve().parents[1] / "fixtures" / "real" / "panda" / "panda.urdf"


def bench_model(joints: int = 6) -> tuple[NominalModel, list[str]]:
    """The built-in PUMA 560 (6 joints) or the Panda arm (7); with the CLI options naming it."""
    if joints == 6:
        return NominalModel.load(), []
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    return NominalModel.load(urdf=PANDA_URDF, joints=arm), [
        "--urdf",
        str(PANDA_URDF),
        "--joints",
        ",".join(arm),
    ]


def write(log: JointLog, path: Path) -> Path:
    from tdofdi_cli.writers import write_log

    write_log(log, path, overwrite=True)
    return path


class Workdir:
    """A temporary folder removed at exit."""

    def __init__(self) -> None:
        self.path = Path(tempfile.mkdtemp(prefix="tdofdi-bench-"))

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, *exc) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def run(cmd: list[str], ok=(0, 1), **kw) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if p.returncode not in ok:
        sys.stderr.write(p.stderr)
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}")
    return p


def timed(cmd: list[str], repeat: int = 3, **kw) -> float:
    """Best wall time of ``cmd`` over ``repeat`` runs, s."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(cmd, **kw)
        best = min(best, time.perf_counter() - t0)
    return best


def peak_rss(cmd: list[str], **kw) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of ``cmd`` in a child process (resource.getrusage of children)."""
    code = (
        "import resource, subprocess, sys, time\n"
        "t0 = time.perf_counter()\n"
        "p = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL)\n"
        "dt = time.perf_counter() - t0\n"
        "print(dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n"
        "sys.exit(0 if p.returncode in (0, 1) else p.returncode)\n"
    )
    p = run([sys.executable, "-c", code, *cmd], **kw)
    dt, rss = p.stdout.split()
    return float(dt), float(rss)


TDOFDI = [sys.executable, "-m", "tdofdi_cli"]
ENV = {**os.environ, "PYTHONWARNINGS": "ignore"}


def calibrate(log_path: Path, thresholds: Path, model_opts: list[str]) -> Path:
    cmd = [*TDOFDI, "-q", "calibrate", str(log_path), "-o", str(thresholds), "--force"]
    run([*cmd, *model_opts], ok=(0,))
    return thresholds


def prefault(gib: float = 4.0) -> None:
    """Touch ``gib`` GiB in a child process once. On a fresh VM the first touch of a guest page
    costs about ten times a later one (measured: 1.07 s then 0.09 s for 288 MB); without this,
    whichever command runs first pays for the VM, not for its own work."""
    code = f"import numpy as np; a = np.ones(int({gib} * 2**30 / 8)); print(a[::4096].sum() > 0)"
    run([sys.executable, "-c", code], ok=(0,))
