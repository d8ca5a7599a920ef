"""One closed-loop run: trajectory, controller, sensors, true plant and faults, sample by sample.

Per sample k (t_k = k T):

1. the encoder reads the true position: q_r = Q(q(t_k) + noise), Q the quantiser of resolution
   ``encoder_resolution`` (rad at the joint), then sensor faults act on the reading;
2. the controller takes v = (q_r(k) − q_r(k−1)) / T (eq. 12; v = 0 at k = 0, the arm at rest)
   and computes the command u(k) on the nominal model (:mod:`.controller`);
3. the actuators deliver u(k) + noise, then actuator faults act on it; the log records u(k);
4. the true plant (:mod:`.plant`) moves over [t_k, t_k + T) under that torque, held constant.

Everything random is drawn up front from ``numpy.random.default_rng`` streams seeded by
``seed`` (one stream per noise source), so a run is deterministic and switching one noise
source off leaves the others unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadOptions
from tdofdi_cli.friction import FRICTION_VELOCITY
from tdofdi_cli.simulate.controller import (
    DEFAULT_DAMPING_RATIO,
    DEFAULT_NATURAL_FREQUENCY,
    ComputedTorqueController,
    pd_gains,
)
from tdofdi_cli.simulate.faults import ActiveFault, Fault, FaultInjector, parse_fault, place_faults
from tdofdi_cli.simulate.plant import Plant, true_model
from tdofdi_cli.simulate.trajectory import PAPER_DQ, PAPER_Q0, QuinticTrajectory

if TYPE_CHECKING:
    from tdofdi_cli.logs.types import JointLog
    from tdofdi_cli.model import NominalModel

# Samples between two progress reports.
_PROGRESS_EVERY = 100


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulated run. Units: rad, s, kg, m, N m.

    Robot (the nominal model, as for the observer): ``robot`` or ``urdf``, ``joints`` (the log's
    joints in order; the model's others are locked).

    Trajectory (:class:`~.trajectory.QuinticTrajectory`): from ``q0`` by ``dq`` (one value per
    joint, log order) in ``duration`` s, then ``hold`` s at rest at the goal; the log has
    round((duration + hold) / sample_time) samples, the first at t = 0 (with ``back``, the
    motion back to q0 and its hold follow: twice as many). Defaults: the paper's q0
    and Δq for a 6-joint robot; otherwise the middle of each joint's range and a move of
    min(π/4, range/4), alternating in sign.

    Controller: computed torque with ``natural_frequency`` ω_n (rad/s) and ``damping_ratio`` ζ,
    one value or one per joint.

    True robot (differs from the nominal model): a ``payload_mass`` kg payload centred at
    ``payload_com`` m in ``payload_frame`` (default: the model's last frame, the flange), a solid
    sphere of ``payload_radius`` m unless ``payload_inertia`` (principal moments, kg m²) is
    given; link masses and inertias times ``link_inertia_scale``; armature times
    1 + ``armature_error``. Joint friction when ``friction``: viscous ``viscous_friction``
    (N m s/rad) and Coulomb ``coulomb_friction`` (N m), default the URDF's <dynamics damping,
    friction>, the Coulomb term smoothed as F_c tanh(v / ``friction_velocity``).

    Sensors and actuators: positions quantised to ``encoder_resolution`` rad (0: not quantised)
    after white Gaussian noise of ``position_noise`` rad; delivered torque = command plus white
    Gaussian noise of ``torque_noise`` N m; with ``log_velocity`` the log carries the true
    velocity plus ``velocity_noise`` rad/s of white noise (a drive's velocity estimate).

    Recording starts ``settle`` s after the controller took over at rest at q0 (holding q0
    meanwhile, with the same noise and no faults), as a real recording starts on an arm
    already under control: the log has no switch-on transient, and the first sample's
    backward-difference velocity uses the last pre-roll reading.

    Logging: ``log_every`` (controller periods between logged samples) is ``(1,)`` for a log
    of every period; ``(5,)`` logs every 5th period; several values, e.g. ``(5, 6)``, draw each
    logged step at random among them (uniformly; repeat a value to weight it: ``(5, 5, 6)``),
    like a PC-side logger at about 1/5.3 of the controller's rate. The controller, plant and
    faults still run at ``sample_time``; the log keeps the rows it logged (the command of the
    logged period, the reading of that period).

    ``faults``: :class:`~.faults.Fault` objects or ``--fault`` strings. ``seed``: the random
    streams. ``substeps``: RK4 steps per period (default: at least 10, at most 0.1 ms each, and
    enough for the friction's stiffness). ``start_time``: log time of the first sample, s.
    """

    robot: str | None = None
    urdf: str | None = None
    joints: tuple[str, ...] | None = None
    q0: tuple[float, ...] | None = None
    dq: tuple[float, ...] | None = None
    duration: float = 5.0
    hold: float = 0.0
    back: bool = False
    sample_time: float = 1e-3
    natural_frequency: float | tuple[float, ...] = DEFAULT_NATURAL_FREQUENCY
    damping_ratio: float | tuple[float, ...] = DEFAULT_DAMPING_RATIO
    payload_mass: float = 1.0
    payload_com: tuple[float, float, float] = (0.0, 0.0, 0.1)
    payload_radius: float = 0.04
    payload_inertia: tuple[float, float, float] | None = None
    payload_frame: str | None = None
    link_inertia_scale: float | tuple[float, ...] = 1.0
    armature_error: float | tuple[float, ...] = 0.0
    friction: bool = True
    viscous_friction: tuple[float, ...] | None = None
    coulomb_friction: tuple[float, ...] | None = None
    friction_velocity: float = FRICTION_VELOCITY
    encoder_resolution: float = 1e-6
    position_noise: float = 0.0
    torque_noise: float = 0.05
    velocity_noise: float = 1e-3
    log_velocity: bool = False
    faults: tuple[Fault | str, ...] = ()
    seed: int = 0
    settle: float = 0.25
    substeps: int | None = None
    start_time: float = 0.0
    log_every: tuple[int, ...] = (1,)

    @classmethod
    def ideal(cls, **overrides: Any) -> SimConfig:
        """True robot = nominal model, no friction, no noise, no quantisation."""
        base: dict[str, Any] = dict(
            payload_mass=0.0,
            friction=False,
            encoder_resolution=0.0,
            position_noise=0.0,
            torque_noise=0.0,
            velocity_noise=0.0,
        )
        base.update(overrides)
        return cls(**base)

    def replace(self, **changes: Any) -> SimConfig:
        return replace(self, **changes)

    def fault_list(self) -> list[Fault]:
        return [parse_fault(f) if isinstance(f, str) else f for f in self.faults]

    def describe(self) -> dict:
        """A JSON-ready description (faults as specification strings)."""
        d = asdict(self)
        d["faults"] = [f.spec for f in self.fault_list()]
        if tuple(d["log_every"]) == (1,):  # every period: as before the option existed
            del d["log_every"]
        if not d["back"]:  # one way: as before the option existed
            del d["back"]
        return d


@dataclass
class SimResult:
    """A simulated run on the grid t_k = k T, k = 0..N−1. Arrays (N, n) in the log's joint order.

    ``q_measured``: the logged position readings (quantised, noisy, faulty), rad;
    ``q_true``, ``v_true``: the true state at t_k, rad and rad/s; ``q_desired``: the reference;
    ``torque_command``: the logged command u(k), N m, held over [t_k, t_k + T);
    ``torque_applied``: what the actuators delivered over that period (noise and actuator faults);
    ``velocity``: logged velocities (rad/s) when ``config.log_velocity``, else None;
    ``time``: k T, s after ``start_time`` (the log time of the first sample). With
    ``config.log_every`` other than (1,), only the logged periods: ``grid`` holds their
    controller period indices k (time = k T).
    """

    joints: tuple[str, ...]
    time: np.ndarray
    q_measured: np.ndarray
    q_true: np.ndarray
    v_true: np.ndarray
    q_desired: np.ndarray
    torque_command: np.ndarray
    torque_applied: np.ndarray
    velocity: np.ndarray | None
    faults: tuple[ActiveFault, ...]
    sample_time: float
    start_time: float
    substeps: int
    robot: str
    config: SimConfig
    warnings: list[str] = field(default_factory=list)
    grid: np.ndarray | None = None

    @property
    def samples(self) -> int:
        return len(self.time)

    def to_joint_log(self, path: str = "<simulated>") -> JointLog:
        """The run as the observer sees a log: measured positions and commanded torques."""
        from tdofdi_cli.logs.defects import logging_pattern, step_counts
        from tdofdi_cli.logs.types import JointLog

        grid = np.arange(self.samples) if self.grid is None else self.grid
        return JointLog(
            path=path,
            format="simulated",
            joints=self.joints,
            time=grid * self.sample_time,
            start_time=self.start_time,
            position=self.q_measured.copy(),
            torque=self.torque_command.copy(),
            sample_time=self.sample_time,
            grid=grid,
            max_step=logging_pattern(step_counts(grid))[1],
            velocity=None if self.velocity is None else self.velocity.copy(),
        )

    def truth(self) -> dict:
        """What ``--truth`` writes: the injected faults, earliest onset first, and the run."""
        faults = sorted(self.faults, key=lambda a: (a.onset_sample, a.index))
        return {
            "faults": [a.truth(self.start_time) for a in faults],
            "sample_time": self.sample_time,
            "samples": self.samples,
            "start_time": self.start_time,
            "joints": list(self.joints),
            "robot": self.robot,
            "config": self.config.describe(),
        }

    def truth_json(self) -> str:
        return json.dumps(self.truth(), indent=2) + "\n"


def _vector(value: Any, n: int, what: str) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape == (1,) and n != 1:
        arr = np.full(n, float(arr[0]))
    if arr.shape != (n,):
        raise BadOptions(f"{what} has {arr.shape[0]} values; give one per joint ({n})")
    if not np.all(np.isfinite(arr)):
        raise BadOptions(f"{what} must be finite numbers")
    return arr


def joint_limits(model: NominalModel) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper position limits (log order); infinite where none (continuous joints)."""
    lo, hi = [], []
    for jm in model.model.joints[1:]:
        if jm.nq == 1:
            lo.append(float(model.model.lowerPositionLimit[jm.idx_q]))
            hi.append(float(model.model.upperPositionLimit[jm.idx_q]))
        else:
            lo.append(-np.inf)
            hi.append(np.inf)
    return model.to_log(np.array(lo)), model.to_log(np.array(hi))


def default_trajectory(model: NominalModel) -> tuple[np.ndarray, np.ndarray]:
    """q0 and Δq (log order) when none are given: the paper's for 6 joints, else mid-range."""
    n = model.n
    if n == 6:
        return np.array(PAPER_Q0), np.array(PAPER_DQ)
    lo, hi = joint_limits(model)
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo) & (hi - lo < 1e6)
    lo, hi = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    q0 = 0.5 * (lo + hi)
    step = np.where(finite, np.minimum(np.pi / 4, 0.25 * (hi - lo)), np.pi / 4)
    sign = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    return q0, sign * step


def _true_plant(config: SimConfig, model: NominalModel, to_model: np.ndarray) -> Plant:
    """The true robot of ``config`` around the nominal ``model`` (parameters in model order)."""
    n = model.n
    try:
        truth_model = true_model(
            model.model,
            payload_mass=config.payload_mass,
            payload_com=config.payload_com,
            payload_inertia=config.payload_inertia,
            payload_radius=config.payload_radius,
            payload_frame=config.payload_frame,
            link_inertia_scale=(
                config.link_inertia_scale
                if np.ndim(config.link_inertia_scale) == 0
                else _vector(config.link_inertia_scale, n, "link inertia scale")[to_model]
            ),
            armature_error=(
                config.armature_error
                if np.ndim(config.armature_error) == 0
                else _vector(config.armature_error, n, "armature error")[to_model]
            ),
        )
    except ValueError as err:
        raise BadOptions(str(err)) from err
    if config.friction:
        viscous = (
            np.asarray(model.model.damping, dtype=float)
            if config.viscous_friction is None
            else _vector(config.viscous_friction, n, "viscous friction")[to_model]
        )
        coulomb = (
            np.asarray(model.model.friction, dtype=float)
            if config.coulomb_friction is None
            else _vector(config.coulomb_friction, n, "Coulomb friction")[to_model]
        )
    else:
        viscous = coulomb = None
    if config.friction_velocity <= 0:
        raise BadOptions("friction velocity must be positive")
    return Plant(truth_model, viscous, coulomb, config.friction_velocity)


class Encoder:
    """Quantisation of a position reading to ``resolution`` rad (0: none)."""

    def __init__(self, resolution: float):
        res = float(resolution)
        if not (res >= 0 and math.isfinite(res)):
            raise BadOptions(f"encoder resolution must be >= 0 rad, not {resolution!r}")
        self.resolution = res
        counts = 1.0 / res if res > 0 else 0.0
        # Divide by an integer count per rad where there is one, so that readings are the
        # doubles nearest to count / counts_per_rad (short, exact decimal text in a CSV log).
        self._per_rad = (
            float(round(counts)) if abs(counts - round(counts)) < 1e-9 * counts else None
        )

    def read(self, q: np.ndarray) -> np.ndarray:
        """The reading of q (rad): the nearest multiple of the resolution."""
        if self.resolution == 0:
            return q
        if self._per_rad is not None:
            return np.round(q * self._per_rad) / self._per_rad
        return np.round(q / self.resolution) * self.resolution


def simulate(
    config: SimConfig,
    model: NominalModel | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SimResult:
    """Run the closed loop of ``config``; ``model`` saves loading the nominal model again.

    ``progress(done, total)`` is called every few samples. Raises :class:`BadOptions` for
    inconsistent settings and :class:`~.faults.FaultSpecError` for faults that do not fit.
    A 5 s run at 1 kHz on the 6-joint default takes about 2 s.
    """
    from tdofdi_cli.model import NominalModel

    if model is None:
        model = NominalModel.load(robot=config.robot, urdf=config.urdf, joints=config.joints)
    n = model.n
    joints = tuple(model.joints)
    T = float(config.sample_time)
    if not (T > 0 and math.isfinite(T)):
        raise BadOptions(f"sample time must be a positive number of seconds, not {T!r}")
    if not (config.duration > 0) or config.hold < 0 or config.settle < 0:
        raise BadOptions("duration must be positive, hold and settle non-negative")
    span = (config.duration + config.hold) * (2 if config.back else 1)
    N = int(round(span / T))
    if N < 2:
        raise BadOptions(f"{span:g} s at T = {T:g} s is under 2 samples")

    q0_def, dq_def = default_trajectory(model)
    q0 = _vector(q0_def if config.q0 is None else config.q0, n, "q0")
    dq = _vector(dq_def if config.dq is None else config.dq, n, "dq")
    back_after = config.duration + config.hold if config.back else None
    traj = QuinticTrajectory(q0, dq, config.duration, back_after)
    time = np.arange(N) * T
    qd_log, vd_log, ad_log = traj.evaluate(time)

    wn = _vector(config.natural_frequency, n, "natural frequency")
    zeta = _vector(config.damping_ratio, n, "damping ratio")
    if np.any(wn <= 0) or np.any(zeta <= 0):
        raise BadOptions("natural frequency and damping ratio must be positive")

    # Internally everything is in the Pinocchio model's joint order.
    perm = np.asarray(model.perm)
    to_model = np.argsort(perm)  # x_model = x_log[to_model]
    kp, kd = pd_gains(wn[to_model], zeta[to_model])

    plant = _true_plant(config, model, to_model)
    controller = ComputedTorqueController(model.model, kp, kd, plant.configuration)
    q_start = q0[to_model]
    substeps = config.substeps or plant.substeps_for(T, q_start)
    if substeps < 1:
        raise BadOptions("substeps must be at least 1")

    active = place_faults(config.fault_list(), joints, T, N)
    injector = FaultInjector(active, perm.tolist(), N)  # log joint i is model joint perm[i]

    # Noise streams, drawn up front (one independent stream per source).
    every = tuple(int(x) for x in config.log_every)
    if (
        not every
        or any(x < 1 for x in every)
        or any(x != y for x, y in zip(every, config.log_every))
    ):
        raise BadOptions(f"log every: whole numbers of periods >= 1, not {config.log_every!r}")
    seeds = np.random.SeedSequence(config.seed).spawn(5)  # the first 4 as without logging
    streams = [np.random.default_rng(s) for s in seeds[:4]]
    pos_noise = (
        streams[0].normal(0.0, config.position_noise, (N, n)) if config.position_noise > 0 else None
    )
    tau_noise = (
        streams[1].normal(0.0, config.torque_noise, (N, n)) if config.torque_noise > 0 else None
    )
    vel_noise = (
        streams[2].normal(0.0, config.velocity_noise, (N, n))
        if config.log_velocity and config.velocity_noise > 0
        else None
    )
    encoder = Encoder(config.encoder_resolution)

    qd, vd, ad = qd_log[:, to_model], vd_log[:, to_model], ad_log[:, to_model]
    Q = np.empty((N, n))
    V = np.empty((N, n))
    R = np.empty((N, n))
    U = np.empty((N, n))
    A = np.empty((N, n))
    q, v = q_start.copy(), np.zeros(n)
    previous: np.ndarray | None = None
    zero_v = np.zeros(n)
    sensor_on, actuator_on = injector.sensor_on, injector.actuator_on
    # Pre-roll: the controller holds q0 for ``settle`` s before the log starts (stream 3).
    n_pre = int(round(config.settle / T))
    hold_v = np.zeros(n)
    for _ in range(n_pre):
        reading = q.copy()
        if config.position_noise > 0:
            reading = reading + streams[3].normal(0.0, config.position_noise, n)
        reading = encoder.read(reading)
        vm = zero_v if previous is None else (reading - previous) / T
        u = controller.command(reading, vm, q_start, hold_v, hold_v)
        tau = u + streams[3].normal(0.0, config.torque_noise, n) if config.torque_noise > 0 else u
        q, v = plant.step(q, v, tau, T, substeps)
        previous = reading
    for k in range(N):
        Q[k], V[k] = q, v
        reading = q + pos_noise[k] if pos_noise is not None else q.copy()
        reading = encoder.read(reading)
        if sensor_on[k]:
            reading = injector.reading(k, float(time[k]), reading, previous)
        vm = zero_v if previous is None else (reading - previous) / T
        u = controller.command(reading, vm, qd[k], vd[k], ad[k])
        tau = u + tau_noise[k] if tau_noise is not None else u.copy()
        if actuator_on[k]:
            tau = injector.torque(k, tau)
        R[k], U[k], A[k] = reading, u, tau
        if k + 1 < N:
            q, v = plant.step(q, v, tau, T, substeps)
        previous = reading
        if progress is not None and (k + 1) % _PROGRESS_EVERY == 0:
            progress(k + 1, N)
    if progress is not None:
        progress(N, N)

    velocity = None
    if config.log_velocity:
        velocity = V[:, perm] + (vel_noise if vel_noise is not None else 0.0)
    warnings = _limit_warnings(model, joints, qd_log)
    rows: Any = slice(None)
    grid = None
    if every != (1,):
        draws = np.random.default_rng(seeds[4]).choice(np.asarray(every), size=N)
        grid = np.concatenate([[0], np.cumsum(draws)])
        grid = grid[grid < N]
        rows = grid
        if len(grid) < 2:
            raise BadOptions(f"logging every {every} periods leaves under 2 samples")
    return SimResult(
        joints=joints,
        time=time[rows],
        q_measured=R[:, perm][rows],
        q_true=Q[:, perm][rows],
        v_true=V[:, perm][rows],
        q_desired=qd_log[rows],
        torque_command=U[:, perm][rows],
        torque_applied=A[:, perm][rows],
        velocity=None if velocity is None else velocity[rows],
        grid=grid,
        faults=tuple(active),
        sample_time=T,
        start_time=float(config.start_time),
        substeps=int(substeps),
        robot=model.name,
        config=config,
        warnings=warnings,
    )


def _limit_warnings(model: NominalModel, joints: Sequence[str], qd: np.ndarray) -> list[str]:
    lo, hi = joint_limits(model)
    out = []
    for i, j in enumerate(joints):
        if (
            np.isfinite(hi[i] - lo[i])
            and hi[i] > lo[i]
            and (qd[:, i].min() < lo[i] - 1e-9 or qd[:, i].max() > hi[i] + 1e-9)
        ):
            out.append(
                f"the trajectory of {j} ({qd[:, i].min():.3f}..{qd[:, i].max():.3f} rad) "
                f"leaves its limits [{lo[i]:.3f}, {hi[i]:.3f}]"
            )
    return out
