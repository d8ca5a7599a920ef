"""The one path from settings and log files to residuals, thresholds and reports.

:class:`Analysis` resolves, once, what a command works with: the nominal model, the observer
configuration and (for detection) the thresholds, and takes every log the same way::

    analysis = Analysis(settings)                       # calibrate, residuals
    th = analysis.calibrate(["a.mcap", "b.mcap"])
    analysis = Analysis(settings, thresholds=th)        # detect, plot
    result = analysis.detect("today.mcap")              # LogResult: report, log, residuals

Commands, the demo, the worker processes of ``--jobs`` and the tests all call it; how the
residuals are held in memory for detection is its private detail.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tdofdi_cli import momentum
from tdofdi_cli.blocks import Block, BlockPath, pose_inertia, with_held
from tdofdi_cli.channels import GROUPS, layout, monitored_groups, prediction_error
from tdofdi_cli.condition import ConditionMeter
from tdofdi_cli.errors import BadOptions, TdofdiError, ThresholdsMismatch
from tdofdi_cli.logs import JointLog, ReadOptions, read_log
from tdofdi_cli.logs.stream import StreamedLog
from tdofdi_cli.model import NominalModel, identified
from tdofdi_cli.momentum import MomentumConfig
from tdofdi_cli.observer import ObserverConfig, Residuals, compute_residuals
from tdofdi_cli.settings import Settings, default, option_name
from tdofdi_cli.thresholds import CalibrationRun, Thresholds, calibrate, check_match

log = logging.getLogger(__name__)


@dataclass
class LogResult:
    """What detection gives for one log: the report (INTERFACE.md, "Detection report"; status
    "error" when the log could not be processed), and the log and its residuals when it was."""

    path: str
    report: dict[str, Any]
    log: JointLog | None = None
    residuals: Residuals | None = None
    # The block-wise path's processing of a long log (then ``residuals`` is None): its
    # residuals again, block after block, for an export that streams (tdofdi_cli.blocks).
    blocks: BlockPath | None = None

    def whole_residuals(self) -> Residuals | None:
        """The residuals of the whole log, computed now when the block-wise path ran (a
        figure of the whole log needs them all)."""
        if self.residuals is not None or self.blocks is None:
            return self.residuals
        b = self.blocks
        whole = b.log.materialize() if isinstance(b.log, StreamedLog) else b.log
        if isinstance(b.config, MomentumConfig):
            res = momentum.compute_residuals(whole, b.model, b.config)
        else:
            res = compute_residuals(whole, b.model, b.config, prediction=True)
        self.residuals = res
        return res

    @property
    def ok(self) -> bool:
        return self.report["status"] != "error"


def _measure(meter: ConditionMeter, blk: Block) -> None:
    assert blk.readings is not None
    q, u, _ = blk.readings
    meter.add(blk.residuals.time, q, u, prediction_error(blk.residuals))


def failure(err: BaseException) -> str:
    """The one-line report of what went wrong on one log: a TdofdiError's message; an OS
    error (the machine's limits: no file descriptor left, a name too long) as its file and
    cause; anything else, a bug, as an internal error."""
    if isinstance(err, TdofdiError):
        return str(err)
    if isinstance(err, OSError):
        from tdofdi_cli.outputs import os_error

        return os_error(err)
    return internal_error(err)


def internal_error(err: BaseException) -> str:
    """The one-line report of an unexpected exception (a bug): its kind and first line."""
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return f"internal error: {type(err).__name__}" + (f": {text}" if text else "")


# Settings of one method only: given with the other method they would be parsed and ignored.
TD_ONLY = ("dynamics", "inertia", "k1", "k2", "delay_compensation")
MOMENTUM_ONLY = ("momentum_gain",)


def observer_config(settings: Settings) -> ObserverConfig | MomentumConfig:
    """The observer configuration the settings select (``observer``: td or momentum).

    A setting of the other method away from its default is refused (BadOptions)."""
    other = MOMENTUM_ONLY if settings.observer == "td" else TD_ONLY
    given = [name for name in other if getattr(settings, name) != default(name)]
    if given:
        names = ", ".join(option_name(name) for name in given)
        raise BadOptions(
            f"{names} {'does' if len(given) == 1 else 'do'} not apply to "
            f"--observer {settings.observer}"
        )
    if settings.observer == "momentum":
        return MomentumConfig(
            gain=tuple(settings.momentum_gain),
            velocity=settings.velocity,  # type: ignore[arg-type]
            friction=settings.friction,  # type: ignore[arg-type]
        )
    return ObserverConfig(
        dynamics=settings.dynamics,  # type: ignore[arg-type]
        inertia=settings.inertia,  # type: ignore[arg-type]
        k1=tuple(settings.k1),
        k2=tuple(settings.k2),
        delay_compensation=settings.delay_compensation,
        velocity=settings.velocity,  # type: ignore[arg-type]
        friction=settings.friction,  # type: ignore[arg-type]
    )


def with_thresholds_model(settings: Settings, th: Thresholds) -> Settings:
    """The thresholds' model when the user named none (no --robot, --urdf or --joints, on the
    command line or in the settings file): the thresholds know what they were made with, so
    ``tdofdi detect --thresholds th.json log`` works for any robot. A model the user names
    is kept, and :func:`check_match` then says if it differs."""
    if settings.robot is not None or settings.urdf is not None or settings.joints is not None:
        return settings
    model = th.config.get("model", {})
    joints = tuple(model.get("joints") or ()) or None
    if model.get("urdf"):
        return replace(settings, urdf=model["urdf"], joints=joints)
    return replace(settings, robot=model.get("name"), joints=joints)


def with_thresholds_observer(settings: Settings, th: Thresholds) -> Settings:
    """The observer settings recorded in the thresholds (the method, its gains, dynamics,
    inertia, delay compensation, velocity source, friction) for every one the user did not
    set (on the command line or in the settings file): detection must run the observer the
    thresholds were calibrated with, as it takes their model (files without a method are
    td's). One the user set is kept, and :func:`check_match` refuses it, naming both
    values, if it differs; a method the user set takes none of the other method's
    settings."""
    from tdofdi_cli.settings import check, default, specs

    known = specs()
    recorded = dict(th.config.get("observer", {}))
    recorded.setdefault("observer", "td")

    def user_set(key: str) -> bool:  # typed (even the default's value), or not the default
        return key in settings.given or getattr(settings, key) != default(key)

    if user_set("observer") and recorded["observer"] != settings.observer:
        return settings
    adopt: dict[str, Any] = {}
    for key, value in recorded.items():
        if key not in known or value is None or user_set(key):
            continue
        adopt[key] = check(key, value)
    if adopt:
        log.info("from the thresholds: %s", ", ".join(f"{k} {v}" for k, v in sorted(adopt.items())))
    return replace(settings, **adopt)


def inertia_max(log: JointLog, model: NominalModel, stride: int = 10) -> np.ndarray:
    """Per joint, the largest diagonal entry of M̂ over the log (every ``stride``-th sample:
    M̂ varies smoothly with the configuration)."""
    q = log.position[::stride]
    return model.batch_terms(q, None, "none", "diagonal", "none").inertia.max(axis=0)


class Analysis:
    """Model, observer configuration and thresholds of one command, resolved once.

    ``thresholds``: for detection. The model is then the thresholds' own unless the settings
    name one (:func:`with_thresholds_model`); whether the options match the thresholds is
    checked once here, and a mismatch is every log's error report (the command still reports
    each log, as the exit codes promise).
    """

    def __init__(
        self,
        settings: Settings,
        thresholds: Thresholds | None = None,
        model: NominalModel | None = None,
    ) -> None:
        if thresholds is not None:
            settings = with_thresholds_model(settings, thresholds)
            settings = with_thresholds_observer(settings, thresholds)
        self.settings = settings
        self.thresholds = thresholds
        self.config = observer_config(settings)
        self.model = model or NominalModel.load(
            robot=settings.robot, urdf=settings.urdf, joints=settings.joints
        )
        fit = thresholds.friction_fit if thresholds is not None else None
        if identified(settings.friction) and fit is not None and len(fit.viscous) == self.model.n:
            # the friction calibration identified (detect, plot, residuals with thresholds);
            # for other joints check_match below says that the joints differ
            self.model = self.model.with_friction(fit)
        log.info("model %s, joints %s", self.model.name, ", ".join(self.model.joints))
        self.config.gains(self.model.n)  # gain vectors of the right length, before any log
        self._mismatch: str | None = None
        if thresholds is not None:
            try:
                check_match(thresholds, self.model, self.config)
            except TdofdiError as err:
                self._mismatch = str(err)

    # -- logs and residuals ------------------------------------------------------------------
    def read(self, path: str, stream: bool = False) -> JointLog:
        """The log at ``path`` (``-``: a CSV log on stdin) for the model's joints.

        ``stream``: a long CSV file may be read for its time base only, its values then
        block by block (``logs.stream.StreamedLog``; when the block-wise path applies)."""
        # The log's own time base, whatever the thresholds' logs had (their steps are a
        # statistic that the bounds scale with, never a setting the log is read with).
        options = ReadOptions.from_settings(self.settings)
        jlog = read_log(path, self.model.joints, options, stream=stream and self.streams())
        log.info(
            "%s: %s, %d samples, T = %.6g s", path, jlog.format, jlog.samples, jlog.sample_time
        )
        return jlog

    def residuals(self, jlog: JointLog, detection: bool = False) -> Residuals:
        """Residuals (31) of a log; with ``detection``, also what detection reads (the torque
        prediction error from the same pass, and room for the filtered and slow channels beside
        the residuals so that detection holds one log-sized array)."""
        method = self.settings.implementation
        if isinstance(self.config, MomentumConfig):  # r, and e for isolation, in one pass
            spare = (len(layout("momentum")) - 2) * self.model.n if detection else 0
            res = momentum.compute_residuals(
                jlog,
                self.model,
                self.config,
                method=method,  # type: ignore[arg-type]
                spare_columns=spare,
            )
        elif not detection:
            return compute_residuals(jlog, self.model, self.config, method=method)  # type: ignore[arg-type]
        else:
            res = compute_residuals(
                jlog,
                self.model,
                self.config,
                method=method,  # type: ignore[arg-type]
                prediction=True,
                spare_columns=(len(GROUPS) - 2) * self.model.n,
            )
        if detection:
            with_held(res, jlog.position, pose_inertia(jlog, self.model))
        return res

    def streams(self) -> bool:
        """Whether the block-wise path applies: either method's batch path."""
        return self.settings.implementation == "batch"

    def whole(self, jlog: JointLog) -> JointLog:
        """``jlog`` with all its values in memory (a streamed log read whole)."""
        return jlog.materialize() if isinstance(jlog, StreamedLog) else jlog

    def block_path(self, jlog: JointLog, groups: int = 2) -> BlockPath | None:
        """The block-wise processing of a log longer than ``block_size`` rows, with the
        time-delayed observer's batch path (the others carry state no window bounds: they
        take the whole-log path); None for the whole-log path. ``groups``: the statistics
        monitored (2: the residuals alone)."""
        if not self.streams() or jlog.samples <= self.settings.block_size:
            return None
        return BlockPath(jlog, self.model, self.config, self.settings.block_size, groups)

    def residual_pieces(self, jlog: JointLog) -> Iterable[Residuals]:
        """The residuals (31) of a log in pieces, in order: block after block for a long log
        (:meth:`block_path`), else the whole log as one piece. The same numbers either way."""
        path = self.block_path(jlog)
        if path is None:
            return [self.residuals(self.whole(jlog))]
        return (blk.residuals for blk in path.blocks())

    # -- calibration -----------------------------------------------------------------------
    def calibration_run(self, source: str | JointLog) -> CalibrationRun:
        """One fault-free log (a path, or a log already read) ready for :meth:`calibrate`."""
        jlog = self.read(source) if isinstance(source, str) else source
        res = self.residuals(jlog, detection=True)
        return CalibrationRun(jlog.path, jlog, res, inertia_max(jlog, self.model))

    def calibrate(
        self,
        sources: Iterable[str | JointLog | CalibrationRun],
        on_log: Callable[[CalibrationRun], None] | None = None,
    ) -> Thresholds:
        """Thresholds from fault-free logs (paths, logs, or their calibration runs already
        made, e.g. on a Dask cluster by :func:`tdofdi_cli.parallel.calibration_runs`), with
        the settings' method, margin, quantile and encoder resolution; ``on_log`` sees each
        run as it is read."""
        from tdofdi_cli.logs.defects import on_grid

        # One controller period per robot: a log read on a coarser grid that is a whole
        # multiple of another's (every 5th period of the same controller) joins the finest.
        given = [self.read(s) if isinstance(s, str) else s for s in sources]
        logs = [g.log if isinstance(g, CalibrationRun) else g for g in given]
        finest = min(jl.sample_time for jl in logs) if logs else 0.0
        runs = []
        for g, jlog in zip(given, logs):
            moved = on_grid(jlog, finest)
            # A run made elsewhere is kept when its log is on the finest grid already; on
            # another grid, its residuals are computed again here, on the finest.
            run = (
                g
                if isinstance(g, CalibrationRun) and moved is jlog
                else self.calibration_run(moved)
            )
            if on_log is not None:
                on_log(run)
            runs.append(run)
        s = self.settings
        if identified(s.friction):  # identify, then the runs' residuals with it
            from tdofdi_cli.frictionfit import fit_friction, without_friction

            reuse = (
                self.model.friction_fit is None
                and without_friction(self.config)
                and s.implementation == "batch"
            )
            without = [r.residuals for r in runs] if reuse else None
            fit = fit_friction([r.log for r in runs], self.model, self.config, without)
            self.model = self.model.with_friction(fit)
            if reuse and isinstance(self.config, MomentumConfig):  # e is linear in τ̂_f
                for r in runs:
                    momentum.add_friction(r.residuals, r.log, self.model, self.config)
            else:
                runs = [replace(r, residuals=self.residuals(r.log, detection=True)) for r in runs]
        resolution = (
            None if s.encoder_resolution is None else np.full(self.model.n, s.encoder_resolution)
        )
        th = calibrate(
            runs,
            self.model,
            self.config,
            method=s.method,
            margin=s.margin,
            quantile=s.quantile,
            resolution=resolution,
        )
        log.info("thresholds from %d logs, %d samples", len(runs), th.statistics["samples"])
        return th

    # -- detection -------------------------------------------------------------------------
    def condition_meter(self) -> ConditionMeter | None:
        """What measures a log's condition figures for the history, when there is one."""
        if self.settings.history is None:
            return None
        return ConditionMeter(self.model, self.config.observer, self.config.friction)

    def detect(
        self, source: str | JointLog, raise_errors: bool = False, whole: bool = False
    ) -> LogResult:
        """The detection result of one log (a path, or a log already read). A log that cannot
        be processed gives a report with status "error" instead of an exception (unless
        ``raise_errors``), so that the other logs of a command are still processed.

        A log longer than ``block_size`` is detected block by block (:mod:`tdofdi_cli.blocks`;
        the same report) unless ``whole``; then the result has no ``residuals`` but
        ``blocks``."""
        from tdofdi_cli.blocks import detect_blocks
        from tdofdi_cli.detect import detect, error_report, unobservable, unobservable_warnings
        from tdofdi_cli.report import finite

        th = self.thresholds
        if th is None:
            raise ThresholdsMismatch("detection needs thresholds")
        path = source if isinstance(source, str) else source.path
        try:
            if self._mismatch is not None:
                raise ThresholdsMismatch(self._mismatch)
            jlog = self.read(source, stream=not whole) if isinstance(source, str) else source
            check_match(th, self.model, self.config)
            groups = monitored_groups(len(th.components), self.model.n)
            blocks = None if whole else self.block_path(jlog, groups)
            res: Residuals | None = None
            meter = self.condition_meter()
            if blocks is not None:
                on_block = None if meter is None else functools.partial(_measure, meter)
                report = detect_blocks(blocks, th, on_block)[0]
            else:
                jlog = self.whole(jlog)
                res = self.residuals(jlog, detection=True)
                report = detect(jlog, res, th, self.model, self.config)
                if meter is not None:
                    meter.add(jlog.time, jlog.position, jlog.torque, prediction_error(res))
            if meter is not None:
                report["condition"] = meter.result().to_dict()
        except TdofdiError as err:
            if raise_errors:
                raise
            return LogResult(path, error_report(path, str(err)))
        except Exception as err:  # a bug on this log must not cost the other logs
            if raise_errors:
                raise
            log.debug("%s: %s", path, type(err).__name__, exc_info=True)
            return LogResult(path, error_report(path, failure(err)))
        blind = unobservable(jlog) if blocks is None else blocks.readings.unobservable(jlog.joints)
        if blind:  # a reading that never moves, or no torque: said, never a silent verdict
            report["unobservable"] = blind
            report["warnings"] += unobservable_warnings(blind)
        damage = jlog.defects.get("damage")
        if damage and damage.get("damaged"):  # salvaged from a damaged file: say so
            report["damage"] = damage
        finite(report)  # a figure the readings could not give is null, and said to be
        return LogResult(path, report, jlog, res, blocks)
