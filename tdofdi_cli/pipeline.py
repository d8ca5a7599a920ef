"""From a log path and settings to residuals, thresholds and reports: the one path every
command takes."""

from __future__ import annotations

from typing import Any

import numpy as np

from tdofdi_cli.errors import TdofdiError
from tdofdi_cli.logs import JointLog, read_log
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import ObserverConfig, Residuals, compute_residuals
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import CalibrationRun, Thresholds, check_match


def with_thresholds_model(settings: Settings, th: Thresholds) -> Settings:
    """The thresholds' model when the user named none (no --robot, --urdf or --joints, on the
    command line or in the settings file): the thresholds know what they were made with, so
    ``tdofdi detect --thresholds th.json log`` works for any robot. A model the user names
    is kept, and :func:`check_match` then says if it differs."""
    from dataclasses import replace

    if settings.robot is not None or settings.urdf is not None or settings.joints is not None:
        return settings
    model = th.config.get("model", {})
    joints = tuple(model.get("joints") or ()) or None
    if model.get("urdf"):
        return replace(settings, urdf=model["urdf"], joints=joints)
    return replace(settings, robot=model.get("name"), joints=joints)


def open_log(path: str, settings: Settings, model: NominalModel) -> JointLog:
    """Read ``path`` for the model's joints with the settings' signal choices."""
    return read_log(
        path,
        model.joints,
        sample_time=settings.sample_time,
        want_velocity=settings.velocity == "logged",
        position_topic=settings.position_topic,
        torque_topic=settings.torque_topic,
        time_source=settings.time_source,
        torque_pairing=settings.torque_pairing,
        columns=settings.columns,
    )


def log_residuals(
    log: JointLog, settings: Settings, model: NominalModel, detection: bool = True
) -> Residuals:
    """Residuals (31) of a log; with ``detection``, also what detection reads (the torque
    prediction error, room for the filtered channel). ``tdofdi residuals`` needs neither."""
    config = settings.observer_config()
    if not detection:
        return compute_residuals(log, model, config, method=settings.implementation)  # type: ignore[arg-type]
    return residuals_for_detection(log, model, config, settings.implementation)


def residuals_for_detection(
    log: JointLog, model: NominalModel, config: ObserverConfig, method: str = "batch"
) -> Residuals:
    # The torque prediction error comes from the residual pass;
    # the residuals leave room for detection's filtered channel (detect.statistics).
    return compute_residuals(
        log,
        model,
        config,
        method=method,  # type: ignore[arg-type]
        prediction=True,
        spare_columns=model.n,
    )


def inertia_max(log: JointLog, model: NominalModel, stride: int = 10) -> np.ndarray:
    """Per joint, the largest diagonal entry of M̂ over the log (every ``stride``-th sample:
    M̂ varies smoothly with the configuration)."""
    q = log.position[::stride]
    return model.batch_terms(q, None, "none", "diagonal").inertia.max(axis=0)


def calibration_run(path: str, settings: Settings, model: NominalModel) -> CalibrationRun:
    log = open_log(path, settings, model)
    return CalibrationRun(path, log, log_residuals(log, settings, model), inertia_max(log, model))


def detect_log(
    path: str, settings: Settings, model: NominalModel, th: Thresholds
) -> tuple[dict[str, Any], JointLog | None, Residuals | None]:
    """The report of one log; a log that cannot be processed gives a report with status
    "error" instead of an exception, so that the other logs are still processed."""
    from tdofdi_cli.detect import detect, error_report

    try:
        config = settings.observer_config()
        check_match(th, model, config, None)  # model and options first: clearer than a read error
        log = open_log(path, settings, model)
        check_match(th, model, config, log.sample_time)
        res = log_residuals(log, settings, model)
        return detect(log, res, th, model, config), log, res
    except TdofdiError as err:
        return error_report(path, str(err)), None, None
