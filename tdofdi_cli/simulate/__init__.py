"""The closed-loop robot simulator behind ``tdofdi simulate``, the fixtures and the tests.

A "true" robot (the nominal model plus a payload, joint friction and optional inertia errors;
:mod:`.plant`) under joint-space computed-torque control on the nominal model (:mod:`.controller`)
follows a quintic trajectory (:mod:`.trajectory`); encoders quantise its positions, actuators add
torque noise, and injected faults (:mod:`.faults`) corrupt readings or delivered torques.
:func:`simulate` runs it; :func:`tdofdi_cli.writers.write_log` writes the result as a log::

    from tdofdi_cli.simulate import SimConfig, simulate
    result = simulate(SimConfig(duration=2.0, faults=("sensor:joint5:drift=0.1@1.0",)))
    log = result.to_joint_log()          # what the observer reads
    result.truth()["faults"][0]["onset_offset"]   # 1.0
"""

from tdofdi_cli.simulate.faults import (
    ActiveFault,
    Fault,
    FaultSpecError,
    parse_fault,
)
from tdofdi_cli.simulate.run import SimConfig, SimResult, simulate
from tdofdi_cli.simulate.trajectory import PAPER_DQ, PAPER_DURATION, PAPER_Q0, QuinticTrajectory

__all__ = [
    "ActiveFault",
    "Fault",
    "FaultSpecError",
    "PAPER_DQ",
    "PAPER_DURATION",
    "PAPER_Q0",
    "QuinticTrajectory",
    "SimConfig",
    "SimResult",
    "parse_fault",
    "simulate",
]
