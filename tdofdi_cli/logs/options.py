"""How a log is read: :class:`ReadOptions`, the log-reading settings of :class:`Settings`.

The defaults are the settings table's (:func:`tdofdi_cli.settings.default`); the commands
build the options from their settings with :meth:`ReadOptions.from_settings`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from tdofdi_cli.settings import default

if TYPE_CHECKING:
    from tdofdi_cli.settings import Settings


def wants_velocity(velocity: str) -> bool:
    """Whether the ``velocity`` setting reads the log's velocities ("logged")."""
    return velocity == "logged"


@dataclass(frozen=True)
class ReadOptions:
    """What :func:`tdofdi_cli.logs.read_log` and :func:`tdofdi_cli.logs.inspect_log` read a
    log with: each field the setting of the same name (``want_velocity``: the ``velocity``
    setting, :func:`wants_velocity`). Topics, time source and pairing apply to MCAP and bags;
    ``columns`` (a column mapping, see :mod:`.csvlog`) and ``time_unit`` to CSV."""

    sample_time: float | None = default("sample_time")
    want_velocity: bool = wants_velocity(default("velocity"))
    position_topic: str | None = default("position_topic")
    torque_topic: str | None = default("torque_topic")
    time_source: str = default("time_source")
    torque_pairing: str = default("torque_pairing")
    columns: str | None = default("columns")
    time_unit: str = default("time_unit")

    @classmethod
    def from_settings(cls, settings: Settings) -> ReadOptions:
        """The read options of ``settings``."""
        given: dict[str, Any] = {
            f.name: getattr(settings, f.name) for f in fields(cls) if f.name != "want_velocity"
        }
        return cls(want_velocity=wants_velocity(settings.velocity), **given)
