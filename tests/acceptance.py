"""Shared machinery of the detection acceptance tests: simulated calibration and test runs.

Calibration runs and test runs use different trajectories and seeds, so the thresholds never
see the runs they are judged on.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.simulate import SimConfig, SimResult, simulate
from tdofdi_cli.thresholds import Thresholds

from .helpers import random_trajectory

JOINTS = tuple(f"joint{i}" for i in range(1, 7))


@lru_cache(maxsize=1)
def model() -> NominalModel:
    return NominalModel.load()


_RUNS: dict[SimConfig, SimResult] = {}


def simulated(config: SimConfig) -> SimResult:
    """The run of ``config``, simulated once per session: the paper's runs and the fault-free
    calibration runs are the same configurations in tests/test_acceptance_cli.py (through
    tests/cli_acceptance.py, which writes them to disk), test_detect_acceptance.py and
    test_momentum_acceptance.py. Nobody changes a result: logs are copies
    (:meth:`SimResult.to_joint_log`) or files written from it."""
    if config not in _RUNS:
        _RUNS[config] = simulate(config, model())
    return _RUNS[config]


def remember(config: SimConfig, sim: SimResult) -> None:
    """Keep ``sim``, the run of ``config`` simulated elsewhere (a worker process), for
    :func:`simulated`."""
    _RUNS[config] = sim


def known(config: SimConfig) -> SimResult | None:
    """The run of ``config`` if this session has simulated it already."""
    return _RUNS.get(config)


def run(T: float, seed: int, faults=(), **traj) -> tuple:
    sim = simulated(SimConfig(sample_time=T, seed=seed, faults=tuple(faults), **traj))
    return sim, sim.to_joint_log(f"sim-{seed}")


@lru_cache(maxsize=4)
def calibration_logs(T: float, runs: int = 8) -> tuple:
    """``runs`` fault-free runs on random trajectories (seeds 1000+), 1.2-4 s moves."""
    rng = np.random.default_rng(1000)
    return tuple(run(T, 1000 + i, **random_trajectory(rng))[1] for i in range(runs))


@lru_cache(maxsize=8)
def thresholds(T: float, delay_compensation: bool = True) -> Thresholds:
    """Thresholds from :func:`calibration_logs` with the paper's observer and threshold
    selection (extremes), or without delay compensation."""
    # the paper's selection: the extremes of the runs (the baseline test compares observers)
    # and the paper's nominal model: no friction in n̂ (the default identifies it)
    settings = Settings(
        observer="td",
        delay_compensation=delay_compensation,
        method="extremes",
        margin=0.5,
        friction="none",
    )
    analysis = Analysis(settings, model=model())
    return analysis.calibrate(list(calibration_logs(T)))


def report(log, th: Thresholds, delay_compensation: bool = True) -> dict:
    settings = Settings(observer="td", delay_compensation=delay_compensation)
    return Analysis(settings, thresholds=th, model=model()).detect(log).report


@dataclass
class Case:
    joint: int  # 0-based
    kind: str  # sensor | actuator
    spec: str
    onset: float
    T: float
    seed: int


FAULT_MODES = {
    "sensor": ["bias=0.001", "drift=0.05", "freeze"],
    "actuator": ["null", "scale=0.4", "offset"],
}
OFFSET = [10.0, 10.0, 5.0, 1.0, 1.0, 1.0]  # N m, about a quarter of each joint's load


def matrix(T: float, seed0: int) -> list[Case]:
    """Every joint x every fault mode, onsets spread over the motion."""
    rng = np.random.default_rng(seed0)
    cases = []
    for j in range(6):
        for kind, modes in FAULT_MODES.items():
            for mode in modes:
                if mode == "offset":
                    mode = f"offset={OFFSET[j] * rng.choice([-1, 1]):g}"
                onset = float(np.round(rng.uniform(0.5, 1.1) / T) * T)
                spec = f"{kind}:{j + 1}:{mode}@{onset:g}"
                cases.append(Case(j, kind, spec, onset, T, seed0 + len(cases)))
    return cases


def expected_visible(sim, case: Case, th: Thresholds) -> bool:
    """Whether the injected fault is big enough to see, from the truth of the run.

    Actuator: the delivered torque departs from the command by more than twice the filtered
    channel's bound. Freeze: the joint moves more than twice the position bound per period.
    Bias and drift as specified are always far above the bounds.
    """
    n = 6
    k = int(round(case.onset / case.T))
    j = case.joint
    if case.kind == "actuator":
        du = sim.torque_applied[k, j] - sim.torque_command[k, j]
        return abs(du) > 2 * th.upper[2 * n + j]
    if "freeze" in case.spec:
        return abs(sim.v_true[k, j]) * case.T > 2 * th.upper[j]
    return True
