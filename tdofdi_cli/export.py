"""Residual export: the residual CSV of INTERFACE.md, and MCAP for Foxglove and PlotJuggler.

The MCAP file (:func:`write_residuals_mcap`) has JSON-encoded messages on three channels, each
with a JSON schema, and a summary section (statistics, channel and chunk indexes), so that
Foxglove and PlotJuggler open it directly. Log time = publish time = the sample's log time in
nanoseconds (the log's own time base: ``start_time`` + seconds after the first sample).

- ``/tdofdi/residuals`` (schema ``tdofdi.Residuals``): one message per sample that has a
  residual (warm-up and gap samples have none and are skipped), fields
  ``{"time": s, "r_pos": {joint: rad}, "r_tau": {joint: N m}}`` (and ``"f_tau"``, the
  filtered torque residual detection also watches, N m, when the thresholds cover it; null
  while its window fills), plus ``"over": {"r_pos": {...}, ...}`` (each component over its
  bound, > 1 is a crossing) when thresholds are known: one plot of ``over`` shows every joint
  against the same line at 1.
- ``/tdofdi/thresholds`` (``tdofdi.Thresholds``): ``{"lower": {...}, "upper": {...}}`` in the
  same layout, at the first and the last sample (a viewer draws the flat line between them).
- ``/tdofdi/events`` (``tdofdi.Event``): one message per detected fault and alarm, at its
  onset, with the report's fields and ``"kind": "fault" | "alarm"``.

The detection report itself is stored too, as the ``report`` entry of the MCAP metadata
record ``tdofdi``.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterable, Iterator
from typing import IO, Any

import numpy as np

from tdofdi_cli import __version__, channels
from tdofdi_cli.channels import GROUPS
from tdofdi_cli.observer import Residuals

RESIDUALS_TOPIC = "/tdofdi/residuals"
THRESHOLDS_TOPIC = "/tdofdi/thresholds"
EVENTS_TOPIC = "/tdofdi/events"


# Rows formatted per block of the residual CSV: bounds the text held in memory at once.
_CSV_BLOCK = 65536


def residuals_csv_text(res: Residuals) -> str:
    """``time`` (log time, s), ``r_pos.<joint>`` (rad), ``r_tau.<joint>`` (N m); empty fields
    where a sample has no residual."""
    buf = io.StringIO()
    write_residuals_csv(res, buf)
    return buf.getvalue()


def write_residuals_csv(res: Residuals | Iterable[Residuals], out: IO[str]) -> None:
    """The residual CSV, block by block: the text pandas' ``to_csv(index=False, na_rep="",
    float_format="%.10g")`` writes for the same frame (``tests/test_export_csv.py``), at about
    four times its speed: one ``%`` format per row instead of one call per cell.

    ``res``: the residuals, or the pieces of a log's residuals in order (the block-wise path,
    :func:`tdofdi_cli.blocks.residual_pieces`): the same text, written piece by piece."""
    pieces = [res] if isinstance(res, Residuals) else res
    for i, piece in enumerate(pieces):
        if i == 0:
            out.write(",".join(["time", *piece.names]) + "\n")
        _csv_rows(piece, out)


def _csv_rows(res: Residuals, out: IO[str]) -> None:
    values = res.values
    width = values.shape[1]
    # Epoch times (1.7e9 s) need their own format: 10 significant digits would drop the fraction.
    row = "%.6f," + ",".join(["%.10g"] * width) + "\n"
    for s in range(0, len(values), _CSV_BLOCK):
        block = values[s : s + _CSV_BLOCK]
        times = (res.start_time + res.time[s : s + _CSV_BLOCK]).tolist()
        full = np.isfinite(block).all(axis=1).tolist()
        lines = []
        for t, r, ok in zip(times, block.tolist(), full):
            if ok:
                lines.append(row % (t, *r))
            else:  # NaN fields are empty
                cells = ["" if x != x else f"{x:.10g}" for x in r]
                lines.append(f"{t:.6f}," + ",".join(cells) + "\n")
        out.write("".join(lines))


def residual_rows(res: Residuals) -> np.ndarray:
    """Indices of samples that have a residual."""
    return np.flatnonzero(res.valid)


def export_format(path: str) -> str:
    """``mcap`` for a ``.mcap`` path, ``csv`` otherwise."""
    return "mcap" if path.lower().endswith(".mcap") else "csv"


# -- MCAP ----------------------------------------------------------------------------------
def monitored(
    res: Residuals, thresholds: Any | None = None, filtered: bool | None = None
) -> tuple[list[str], np.ndarray]:
    """Names and values (N, g n) of what the thresholds bound: the residuals, plus the
    window channels (:mod:`tdofdi_cli.channels`) the thresholds cover (or, without
    thresholds, all channels when ``filtered`` is true)."""
    if thresholds is not None:
        count = channels.monitored_groups(len(thresholds.components), len(res.joints))
    else:
        count = len(channels.GROUPS) if filtered else 2
    return channels.monitored(res, count)


def groups(names: list[str]) -> list[str]:
    """The component prefixes in ``names`` (r_pos, r_tau, ...), in order."""
    return list(dict.fromkeys(c.split(".", 1)[0] for c in names))


def _per_joint(joints: tuple[str, ...], unit: str, what: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": f"{what}, {unit}, per joint",
        "properties": {j: {"type": "number", "description": f"{j}, {unit}"} for j in joints},
    }


def _components(
    joints: tuple[str, ...], prefixes: list[str], what: str, unitless: bool = False
) -> dict:
    return {
        "type": "object",
        "properties": {
            g: _per_joint(joints, "1" if unitless else GROUPS.get(g, (g, ""))[1], f"{what} {g}")
            for g in prefixes
        },
    }


def residual_schemas(joints: tuple[str, ...], prefixes: list[str]) -> dict[str, dict[str, Any]]:
    """The JSON schema of each channel's messages, by topic."""
    residuals = _components(joints, prefixes, "value of")
    residuals["title"] = "tdofdi.Residuals"
    residuals["description"] = "The decoupled residual vector (31) at one sample"
    residuals["properties"] = {
        "time": {"type": "number", "description": "log time of the sample, s"},
        **residuals["properties"],
        "over": _components(joints, prefixes, "over its bound (>1: crossing):", unitless=True),
    }
    bound = {
        "type": "object",
        "title": "tdofdi.Thresholds",
        "description": "Calibrated lower and upper bounds of every residual component",
        "properties": {
            "lower": _components(joints, prefixes, "lower bound of"),
            "upper": _components(joints, prefixes, "upper bound of"),
        },
    }
    event = {
        "type": "object",
        "title": "tdofdi.Event",
        "description": "A detected fault (primary) or alarm (a consequence on another joint)",
        "properties": {
            "kind": {"type": "string", "enum": ["fault", "alarm"]},
            "joint": {"type": "string"},
            "type": {
                "type": "string",
                "enum": ["sensor", "actuator", "consequence"],
                "description": "a fault's class; consequence for an alarm",
            },
            "mode": {
                "type": "string",
                "description": "sensor: bias, drift, freeze; actuator: offset, scale, null",
            },
            "onset_time": {"type": "number", "description": "log time, s"},
            "onset_offset": {"type": "number", "description": "s after the first sample"},
            "onset_iso": {"type": "string", "description": "ISO 8601 UTC (absolute log time)"},
            "end_time": {"type": "number", "description": "log time the fault ended, s"},
            "end_offset": {"type": "number", "description": "s after the first sample"},
            "end_iso": {"type": "string", "description": "ISO 8601 UTC (absolute log time)"},
            "size": {"type": "number", "description": "estimated fault size, in unit"},
            "unit": {"type": "string"},
            "rate": {"type": "number", "description": "drift rate, rad/s"},
            "ratio": {"type": "number", "description": "delivered over commanded torque"},
            "frozen_at": {"type": "number", "description": "the frozen reading, rad"},
            "components": {"type": "array", "items": {"type": "string"}},
            "caused_by": {"type": "string", "description": "an alarm's fault's joint"},
            "cause_type": {"type": "string", "enum": ["sensor", "actuator"]},
        },
    }
    return {RESIDUALS_TOPIC: residuals, THRESHOLDS_TOPIC: bound, EVENTS_TOPIC: event}


def _split(
    values: np.ndarray, joints: tuple[str, ...], prefixes: list[str]
) -> dict[str, dict[str, float]]:
    """{prefix: {joint: value}}; a NaN (no value yet, e.g. while the filter's window fills)
    is left out, which viewers show as a gap. (Python floats first: a NumPy scalar a value
    made this the export's bottleneck.)"""
    n = len(joints)
    row = np.asarray(values, dtype=float).tolist()
    return {
        g: {j: v for j, v in zip(joints, row[gi * n : (gi + 1) * n]) if math.isfinite(v)}
        for gi, g in enumerate(prefixes)
    }


def _ns(seconds: float) -> int:
    return max(0, int(round(seconds * 1e9)))


def write_residuals_mcap(
    res: Residuals | Iterable[tuple[Residuals, np.ndarray]],
    out: IO[bytes],
    thresholds: Any | None = None,
    report: dict[str, Any] | None = None,
    joints: tuple[str, ...] | None = None,
    sample_time: float | None = None,
) -> dict[str, int]:
    """Write the residuals (and thresholds and events, when given) as MCAP to ``out``.

    ``thresholds`` is a :class:`~tdofdi_cli.thresholds.Thresholds`, ``report`` a detection
    report (its faults and alarms become ``/tdofdi/events``). Times before the log time 0
    (negative start times) are clipped to 0, which MCAP cannot represent. Returns the number
    of messages per topic.

    ``res``: the residuals, or the pieces of a log in order with their monitored values
    ((rows, g n), :func:`monitored`'s), from the block-wise path (then ``joints`` and
    ``sample_time`` given): the same file, written piece by piece."""
    from mcap.writer import Writer

    if isinstance(res, Residuals):
        joints, sample_time = tuple(res.joints), float(res.sample_time)
        names, values = monitored(res, thresholds)
        pieces: Iterable[tuple[Residuals, np.ndarray]] = [(res, values)]
    else:
        assert joints is not None and sample_time is not None
        pieces = res
        count = 2
        if thresholds is not None:
            count = channels.monitored_groups(len(thresholds.components), len(joints))
        names = channels.statistic_names(joints, count)
    prefixes = groups(names)
    writer = Writer(out)
    writer.start(profile="", library=f"tdofdi {__version__}")
    schemas = residual_schemas(joints, prefixes)
    topics = [RESIDUALS_TOPIC]
    if thresholds is not None:
        topics.append(THRESHOLDS_TOPIC)
    if report is not None:
        topics.append(EVENTS_TOPIC)
    channel: dict[str, int] = {}
    for topic in topics:
        schema = schemas[topic]
        sid = writer.register_schema(
            name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
        )
        channel[topic] = writer.register_channel(
            topic=topic, message_encoding="json", schema_id=sid
        )
    counts = dict.fromkeys(topics, 0)

    def put(topic: str, t: float, message: dict[str, Any]) -> None:
        ns = _ns(t)
        writer.add_message(
            channel[topic],
            log_time=ns,
            publish_time=ns,
            data=json.dumps(message, allow_nan=False).encode(),
            sequence=counts[topic],
        )
        counts[topic] += 1

    events = []
    if report is not None:
        events = [("fault", f) for f in report.get("faults", [])]
        events += [("alarm", a) for a in report.get("alarms", [])]
        events.sort(key=lambda e: e[1]["onset_time"])
    ev = 0
    # Messages in log-time order: events interleaved with the residual samples; the
    # thresholds at the first and the last sample with a residual (one row of look-ahead).
    first = True
    for t, row, over_row, last in _with_last(_samples(pieces, thresholds)):
        while ev < len(events) and events[ev][1]["onset_time"] <= t:
            kind, e = events[ev]
            put(EVENTS_TOPIC, e["onset_time"], {"kind": kind, **e})
            ev += 1
        if thresholds is not None and (first or last):
            put(
                THRESHOLDS_TOPIC,
                t,
                {
                    "lower": _split(thresholds.lower, joints, prefixes),
                    "upper": _split(thresholds.upper, joints, prefixes),
                },
            )
        first = False
        msg: dict[str, Any] = {"time": t, **_split(row, joints, prefixes)}
        if over_row is not None:
            msg["over"] = _split(over_row, joints, prefixes)
        put(RESIDUALS_TOPIC, t, msg)
    for kind, e in events[ev:]:
        put(EVENTS_TOPIC, e["onset_time"], {"kind": kind, **e})
    meta = {"joints": ",".join(joints), "sample_time": repr(float(sample_time))}
    if report is not None:
        meta["report"] = json.dumps(report, allow_nan=False)
        meta["log"] = str(report.get("log", ""))
        meta["status"] = str(report.get("status", ""))
    writer.add_metadata("tdofdi", meta)
    writer.finish()
    return counts


def _samples(
    pieces: Iterable[tuple[Residuals, np.ndarray]], thresholds: Any | None
) -> Iterator[tuple[float, np.ndarray, np.ndarray | None]]:
    """(log time, monitored values, values over their bounds) of every sample with a
    residual, piece after piece."""
    for res, values in pieces:
        times = res.start_time + res.time
        over = None if thresholds is None else thresholds.normalised(values)
        for k in residual_rows(res):
            yield float(times[k]), values[k], None if over is None else over[k]


def _with_last(items: Iterator[tuple[Any, ...]]) -> Iterator[tuple[Any, ...]]:
    """Each item with a flag: whether it is the last."""
    it = iter(items)
    try:
        prev = next(it)
    except StopIteration:
        return
    for item in it:
        yield (*prev, False)
        prev = item
    yield (*prev, True)
