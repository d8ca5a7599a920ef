"""Long logs for the block path's tests: blocks of EDGE rows (the smallest block), the block
edges placed at gaps, at fault onsets and inside events; the defects a streamed log must get
through; the fixture that makes every CSV file stream."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.channels import ANCHOR
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import Thresholds

from .conftest import write_csv
from .synthetic import kinematic_log

EDGE = ANCHOR  # the smallest block: edges at 8192, 16384, 24576 rows
ROWS = 3 * EDGE + 5000


def healthy_thresholds(model: NominalModel, tmp: Path, T: float, every: int = 1) -> Thresholds:
    """Thresholds calibrated on one fault-free log (period ``T``, logged every ``every``
    periods) written to ``tmp``."""
    healthy = kinematic_log(model, np.arange(20000) * every, T, seed=11)
    path = write_csv(tmp / f"healthy-{T}-{every}.csv", healthy)
    return Analysis(Settings()).calibrate([str(path)])


def gaps_at_edges() -> np.ndarray:
    """Grid points of a log whose row EDGE is the first after a 40-period gap, whose row
    2 EDGE - 1 is the last before a 7-period gap, and whose row 3 EDGE follows a skipped
    sample."""
    g = list(range(EDGE))
    g += list(range(EDGE + 40, EDGE + 40 + EDGE - 1))
    nxt = g[-1] + 8
    g += list(range(nxt, nxt + EDGE + 1))
    nxt = g[-1] + 2
    g += list(range(nxt, nxt + ROWS - len(g)))
    return np.array(g)


def block_case(model: NominalModel, name: str, full: bool = False) -> tuple[JointLog, float, int]:
    """(log, controller period, logged every k periods) of one test case (``full``: the
    torque of the full model, :func:`kinematic_log`)."""
    T, every = 1e-3, 1
    grid = np.arange(ROWS)
    if name == "sub-sampled":  # a 2 ms controller logged every 5 periods
        T, every = 2e-3, 5
        grid = np.arange(ROWS) * 5
    if name == "gaps at edges":
        grid = gaps_at_edges()
    log = kinematic_log(model, grid, T, start=1.7e9 if name == "jitter" else 0.0, full=full)
    q, u = log.position, log.torque
    if name in ("onsets at edges", "gaps at edges", "sub-sampled", "jitter"):
        u[EDGE:, 1] += 12.0  # an actuator fault from the first row of block 2 to the end
        q[2 * EDGE - 1 :, 4] += 2e-4  # a sensor bias on the last row of block 2
        k = 3 * EDGE + 100  # a drift in block 4, lasting to the end
        q[k:, 2] += 0.05 * (log.time[k:] - log.time[k])
    if name == "events across edges":
        for a in (EDGE - 60, 2 * EDGE - 5, 3 * EDGE - 150):  # pulses that straddle edges
            u[a : a + 200, 1] -= 8.0
    return log, T, every


def defective(log: JointLog, name: str) -> JointLog:
    """``log`` with the defect ``name`` around the block edges (itself for other names)."""
    if name == "nan rows":  # empty fields around the first edge: dropped, gaps
        q = log.position.copy()
        q[[EDGE - 3, EDGE + 2, 2 * EDGE], 1] = np.nan
        return replace(log, position=q)
    if name == "implausible":
        u = log.torque.copy()
        u[[100, 2 * EDGE + 7], 3] = 1e300
        return replace(log, torque=u)
    if name == "out of order":  # two stamps swapped: sorted, which needs the values
        rows = np.arange(log.samples)
        rows[[EDGE + 10, EDGE + 11]] = rows[[EDGE + 11, EDGE + 10]]
        return replace(
            log, time=log.time[rows], position=log.position[rows], torque=log.torque[rows]
        )
    if name == "repeated":
        twice = np.sort(np.r_[np.arange(log.samples), [EDGE - 1, EDGE, 2 * EDGE + 3]])
        return replace(
            log, time=log.time[twice], position=log.position[twice], torque=log.torque[twice]
        )
    if name == "repeated positions":  # the same readings with a new stamp, on a clean clock
        q = log.position.copy()
        q[EDGE + 5] = q[EDGE + 4]
        return replace(log, position=q)
    if name == "repeated reading":  # positions and torques again, stamped late, clean clock
        q, u = log.position.copy(), log.torque.copy()
        q[EDGE + 5], u[EDGE + 5] = q[EDGE + 4], u[EDGE + 4]
        return replace(log, position=q, torque=u)
    if name == "repeated positions, jittery clock":  # its torques changed: a sample
        q = log.position.copy()
        q[EDGE + 5] = q[EDGE + 4]
        step = float(np.median(np.diff(log.time)))
        jitter = np.random.default_rng(1).uniform(-0.2, 0.2, log.samples) * step
        return replace(log, position=q, time=log.time + jitter)
    return log


@pytest.fixture
def streaming(monkeypatch):
    """Every CSV file streams (as one of 64 MB and more does), in chunks of 5000 rows: chunk
    edges fall everywhere, block edges too; and every array of a log's length is
    file-backed (as a long log's are), its pages let go as the pieces and blocks pass."""
    from tdofdi_cli.logs import csvlog, spill

    monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)
    monkeypatch.setattr(csvlog, "CHUNK_ROWS", 5000)
    monkeypatch.setattr(spill, "PAGED_FROM", 0)
