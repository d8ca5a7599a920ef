"""Histories of daily logs, drawn at random: one robot cell running its program once a day,
healthy or with one joint wearing out. Shared by ``tests/test_trend.py`` and
``benchmarks/trend.py``.

A draw (:func:`draw`) is one cell: a built-in robot (PUMA 560, UR5e, UR10e, Panda) whose true
plant has a payload the model lacks and joint friction, its controller at 250 Hz-1 kHz, one
program (a random quintic move out and back, every joint moving both ways, with rests),
calibrated on three fault-free runs before day 0. Each day's run differs from the others as
real runs do: the noise, and the friction of every joint by a common factor (temperature,
lubrication) with a spread of 1-4 % per draw, plus half that per joint. A worn joint's friction
coefficient (Coulomb by default) rises by ``rate`` of its value a day from ``start``
(:mod:`tdofdi_cli.simulate.wear`). Every log is a CSV file, its first stamp that day's date at
a random hour.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .hostclass import COULOMB, SIM_ROBOTS, _sim_model

DAY = 86400.0
# The Coulomb law's smoothing in the true plant, rad/s: wide enough that its stiffness on the
# light wrists leaves the integrator steps of a few tenths of a millisecond.
FRICTION_VELOCITY = 0.1
START = 1.7e9  # day 0, s since the epoch (2023-11-14)


@dataclass
class Cell:
    """One drawn history: the robot, its program, its day-to-day spread and its wear."""

    seed: int
    robot: str
    sample_time: float
    q0: tuple[float, ...]
    dq: tuple[float, ...]
    duration: float
    hold: float
    payload: float
    torque_noise: float
    spread: float
    viscous: np.ndarray
    coulomb: np.ndarray
    worn: int | None = None  # 0-based joint
    figure: str = "coulomb"
    rate: float = 0.0
    start: float = 0.0

    @property
    def joints(self) -> tuple[str, ...]:
        return tuple(_sim_model(self.robot).joints)

    @property
    def worn_joint(self) -> str | None:
        return None if self.worn is None else self.joints[self.worn]

    def friction(self, day: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The true viscous and Coulomb friction on ``day`` (a day's draw of the spread)."""
        n = len(self.coulomb)
        factor = (1 + rng.normal(0, self.spread)) * (1 + rng.normal(0, self.spread / 2, n))
        viscous, coulomb = self.viscous * factor, self.coulomb * factor
        if self.worn is not None:
            wear = 1 + self.rate * max(0.0, day - self.start)
            (coulomb if self.figure == "coulomb" else viscous)[self.worn] *= wear
        return viscous, coulomb


def draw(
    seed: int,
    worn: bool,
    rate: float = 0.01,
    start: float = 20.0,
    figure: str = "coulomb",
    robot: str | None = None,
) -> Cell:
    """A cell drawn with ``seed``; ``worn``: one joint's ``figure`` rises ``rate`` a day from
    day ``start``."""
    from tdofdi_cli.simulate.run import default_trajectory, joint_limits

    rng = np.random.default_rng(seed)
    robot = robot or str(rng.choice(SIM_ROBOTS))
    model = _sim_model(robot)
    n = model.n
    q_mid, _ = default_trajectory(model)
    lo, hi = joint_limits(model)
    span = np.where(np.isfinite(hi - lo), hi - lo, 2 * np.pi)
    q0 = q_mid + rng.uniform(-0.15, 0.15, n) * np.minimum(span, 2.0)
    dq = rng.uniform(0.4, 1.0, n) * rng.choice([-1.0, 1.0], n)
    q0 = np.clip(q0, lo + 0.1 + np.maximum(-dq, 0), hi - 0.1 - np.maximum(dq, 0))
    viscous, coulomb = model.friction_coefficients
    if robot in COULOMB:
        coulomb = np.asarray(COULOMB[robot], dtype=float) * float(rng.uniform(0.5, 1.5))
    cell = Cell(
        seed=seed,
        robot=robot,
        sample_time=float(rng.choice([1e-3, 2e-3, 4e-3])),
        q0=tuple(q0),
        dq=tuple(dq),
        duration=float(rng.uniform(0.8, 1.5)),
        hold=float(rng.uniform(0.2, 0.4)),
        payload=float(rng.uniform(0.0, 1.0)),
        torque_noise=float(rng.uniform(0.02, 0.2)),
        spread=float(rng.uniform(0.01, 0.04)),
        viscous=np.asarray(viscous, dtype=float),
        coulomb=np.asarray(coulomb, dtype=float),
    )
    if worn:
        moving = np.flatnonzero(cell.coulomb > 0) if figure == "coulomb" else np.arange(n)
        cell.worn = int(rng.choice(moving))
        cell.figure, cell.rate, cell.start = figure, rate, start
    return cell


def _substeps(cell: Cell, config: Any) -> int:
    """RK4 steps per period: h λ <= 1 for the friction's stiffness λ, steps of at most 0.4 ms
    (the simulator's default, 0.1 ms, is for the paper's figures; a trend's figures are
    means over thousands of samples)."""
    from tdofdi_cli.simulate.run import _true_plant

    model = _sim_model(cell.robot)
    plant = _true_plant(config, model, np.arange(model.n))
    return plant.substeps_for(cell.sample_time, np.asarray(cell.q0), minimum=2, max_step=4e-4)


def write_day(cell: Cell, day: int, path: Path) -> Path:
    """The cell's run of ``day`` (negative: a calibration run before day 0) as a CSV log."""
    from tdofdi_cli.simulate import SimConfig, simulate
    from tdofdi_cli.writers import write_log

    rng = np.random.default_rng([cell.seed, day + 1000])
    viscous, coulomb = cell.friction(day, rng)
    hour = float(rng.uniform(1.0, 23.0)) * 3600.0
    config: dict[str, Any] = dict(
        robot=cell.robot,
        sample_time=cell.sample_time,
        q0=cell.q0,
        dq=cell.dq,
        duration=cell.duration,
        hold=cell.hold,
        back=True,
        payload_mass=cell.payload,
        torque_noise=cell.torque_noise,
        viscous_friction=tuple(viscous),
        coulomb_friction=tuple(coulomb),
        friction_velocity=FRICTION_VELOCITY,
        seed=int(rng.integers(1 << 30)),
        start_time=START + day * DAY + hour,
    )
    model = _sim_model(cell.robot)
    sim = simulate(SimConfig(**config, substeps=_substeps(cell, SimConfig(**config))), model)
    write_log(sim, path, "csv", overwrite=True)
    return path
