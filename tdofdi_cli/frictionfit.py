"""Joint friction identified from fault-free logs, for ``--friction fit``.

The nominal model of a real robot often has no friction (a URDF without ``<dynamics>``) while
the joints have identified Coulomb friction of tens of N m. Left to the paper's disturbance δ,
each velocity reversal is a real step of 2 F_c in the torque prediction error e (eq. 21's
η̂_d, in N m: T⁻¹ M̂ η̂_d,v), which sets the bounds of the windowed channels, and a torque that
starts the arm moving (a push at rest) is half hidden by the friction it meets. The paper's
n(q, q̇) includes the viscous F q̇ (eq. 1); this adds the Coulomb term with the smooth sign of
:mod:`tdofdi_cli.friction` and identifies both from the calibration logs themselves.

n̂ enters e linearly (e(k) = T⁻¹ M̂ [v(k) - v(k-1)] - u(k-1) + n̂(z(k-1)), eq. 21 with
measured-state evaluation), so e with friction τ̂_f in n̂ is e without it plus τ̂_f(v(k-1)).
Two passes of the observer give, row by row and exactly as the observer sees them (variable
steps, gaps, logged or differenced velocities): e without friction, and the velocity n̂ is
evaluated at (a pass with B = 1, F_c = 0 less the first). The fit itself is
:func:`tdofdi_cli.friction.identify_friction`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tdofdi_cli.channels import prediction_error
from tdofdi_cli.friction import FRICTION_VELOCITY, FrictionFit, identify_friction
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import IDENTIFIED, NominalModel, identified
from tdofdi_cli.momentum import MomentumConfig
from tdofdi_cli.observer import ObserverConfig, Residuals, compute_residuals


def _fixed(n: int, viscous: float, coulomb: float) -> FrictionFit:
    return FrictionFit(
        viscous=(viscous,) * n,
        coulomb=(coulomb,) * n,
        velocity=(FRICTION_VELOCITY,) * n,
        identified=(False,) * n,
    )


def without_friction(config: ObserverConfig | MomentumConfig) -> bool:
    """Whether residuals computed with ``config`` on a model with no friction identified
    have the e :func:`fit_friction` starts from (its first pass): ``--friction fit`` and,
    for the time-delayed observer, delay compensation (e is its η̂_d)."""
    if not identified(config.friction):
        return False
    return isinstance(config, MomentumConfig) or config.delay_compensation


def fit_friction(
    logs: list[JointLog],
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    without: list[Residuals] | None = None,
) -> FrictionFit:
    """B, F_c and v_ε per joint from fault-free ``logs`` (see the module docstring); joints
    whose motion does not show the friction get none (zero). ``config``: the observer the
    thresholds are for. The momentum observer's unmodelled torque is its momentum balance e
    (the same physics, n̂_p at v(k−1)), whose level nothing removes: its fit has no constant
    per log, and one direction of motion with the arm at rest shows the Coulomb term.
    ``without``: each log's residuals without friction when they were computed already
    (:func:`without_friction`): they are the first pass, and for the momentum observer the
    velocity n̂_p reads is known without the second (``momentum.friction_velocity``)."""
    n = model.n
    zero = model.with_friction(None)
    unit = model.with_friction(_fixed(n, 1.0, 0.0))
    momentum = isinstance(config, MomentumConfig)
    velocities, errors = [], []
    for i, log in enumerate(logs):
        given = None if without is None else without[i]
        if isinstance(config, MomentumConfig):
            from tdofdi_cli.momentum import compute_residuals as momentum_residuals
            from tdofdi_cli.momentum import friction_velocity

            cfg = replace(config, friction=IDENTIFIED)
            if given is not None:
                errors.append(prediction_error(given))
                velocities.append(friction_velocity(log, given, cfg))
                continue
            e0 = prediction_error(momentum_residuals(log, zero, cfg))
            e1 = prediction_error(momentum_residuals(log, unit, cfg))
        else:
            td = replace(config, friction=IDENTIFIED, delay_compensation=True)
            e0 = (
                prediction_error(given)
                if given is not None
                else prediction_error(compute_residuals(log, zero, td, prediction=True))
            )
            e1 = prediction_error(compute_residuals(log, unit, td, prediction=True))
        velocities.append(e1 - e0)  # B v(k-1) with B = 1
        errors.append(e0)
    return identify_friction(velocities, errors, np.zeros(n), np.zeros(n), constant=not momentum)
