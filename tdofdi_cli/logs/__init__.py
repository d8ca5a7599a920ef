"""Log readers: every supported file becomes a :class:`JointLog`.

``read_log`` is the one entry point the commands use.
"""

from __future__ import annotations

from tdofdi_cli.logs.types import JointLog

__all__ = ["JointLog", "read_log"]


def read_log(
    path: str,
    joints: tuple[str, ...],
    sample_time: float | None = None,
    want_velocity: bool = False,
    position_topic: str | None = None,
    torque_topic: str | None = None,
    time_source: str = "header",
    torque_pairing: str = "next",
) -> JointLog:
    """Read the log at ``path`` (``-``: a CSV log on stdin) for ``joints``.

    Topic, time-source and pairing choices apply to MCAP and bags only.
    """
    from tdofdi_cli.logs.csvlog import read_csv_log

    return read_csv_log(path, joints, sample_time=sample_time, want_velocity=want_velocity)
