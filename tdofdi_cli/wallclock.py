"""Log times as wall-clock dates, and byte counts for people.

A log's time is *absolute* when it counts seconds since the Unix epoch (MCAP and bag log
times always do; a CSV ``time`` column may). tdofdi takes a time as absolute when it is at
least :data:`EPOCH_FROM` (2001-09-09T01:46:40Z) and below :data:`EPOCH_UNTIL` (2286-11-20):
a relative clock (seconds since the recording or the controller started) does not reach a
billion seconds (31 years), and larger numbers are not seconds (ns, µs stamps). Reports,
``inspect``, the history and its trends all take this one rule.
"""

from __future__ import annotations

import datetime as _dt

EPOCH_FROM = 1e9  # s since the epoch: 2001-09-09T01:46:40Z
EPOCH_UNTIL = 1e10  # 2286-11-20


def is_absolute(t: float | None) -> bool:
    """Whether ``t`` (s) reads as seconds since the epoch (see the module doc)."""
    return t is not None and t == t and EPOCH_FROM <= t < EPOCH_UNTIL


def iso_utc(t: float, digits: int = 3, resolution: int | None = None) -> str:
    """``t`` (s since the epoch) in ISO 8601 UTC, ``2023-11-14T22:13:20.123Z``: rounded to
    ``resolution`` decimals of the second (default: ``digits``), shown to ``digits`` (the
    further decimals cut)."""
    places = digits if resolution is None else resolution
    stamp = _dt.datetime.fromtimestamp(round(t, places), tz=_dt.timezone.utc)
    text = stamp.strftime("%Y-%m-%dT%H:%M:%S")
    if digits > 0:
        text += f".{stamp.microsecond:06d}"[: digits + 1]
    return text + "Z"


def iso_sample(t: float, sample_time: float | None = None) -> str:
    """:func:`iso_utc` of a sample's time in a report: rounded to the microsecond, shown to
    the millisecond (2023-11-14T22:13:20.001Z), or to the microsecond when the log's
    ``sample_time`` is below 1 ms."""
    fine = sample_time is not None and sample_time < 1e-3
    return iso_utc(t, 6 if fine else 3, resolution=6)


def iso_or_none(t: float | None, digits: int = 3) -> str | None:
    """:func:`iso_utc` of an absolute time, None for a relative one."""
    return iso_utc(t, digits) if t is not None and is_absolute(t) else None


def human_bytes(n: int | None) -> str:
    """``1536`` -> ``1.50 KiB`` (binary prefixes, as ``mcap info`` and ``ros2 bag info``)."""
    if n is None:
        return "-"
    if n < 1024:
        return f"{n} B"
    size = float(n)
    for unit in ("KiB", "MiB", "GiB", "TiB"):
        size /= 1024.0
        if size < 1024 or unit == "TiB":
            return f"{size:.3g} {unit}"
    raise AssertionError("unreachable")


def plural(n: int, word: str, many: str | None = None) -> str:
    """``1 row``, ``2 rows``; ``many`` for irregular plurals."""
    return f"{n} {word if n == 1 else (many or word + 's')}"
