"""From a log path and settings to residuals: the one path every command takes."""

from __future__ import annotations

from tdofdi_cli.logs import JointLog, read_log
from tdofdi_cli.model import NominalModel
from tdofdi_cli.observer import Residuals, compute_residuals
from tdofdi_cli.settings import Settings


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
    )


def log_residuals(log: JointLog, settings: Settings, model: NominalModel) -> Residuals:
    return compute_residuals(
        log,
        model,
        settings.observer_config(),
        method=settings.implementation,  # type: ignore[arg-type]
    )
