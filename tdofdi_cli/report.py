"""Rendering detection reports: jsonl, json, csv (one row per fault and alarm), a table.

The machine formats are stable (INTERFACE.md); the table is for people.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from tdofdi_cli.wallclock import is_absolute, iso_sample

FORMATS = ("table", "json", "jsonl", "csv")

# The CSV columns: these first (the first ten are the original ones, in their order), then any
# other field an event carries, so that no field is ever dropped.
CSV_FIELDS = [
    "log",
    "status",
    "joint",
    "type",
    "onset_time",
    "onset_offset",
    "size",
    "unit",
    "components",
    "error",
    "kind",
    "mode",
    "rate",
    "ratio",
    "rise_time",
    "frozen_at",
    "alternative",
    "cause_type",
    "caused_by",
    "onset_iso",
    "end_time",
    "end_offset",
    "end_iso",
    "detection_offset",
    "peak_over_threshold",
    "start_time",
    "sample_time",
    "samples",
    "duration",
    "warnings",
]
# Fields of a log (not of one event) repeated on each of its rows.
_LOG_FIELDS = ("start_time", "sample_time", "samples", "duration")


# Why a figure of an event is null when nothing more precise is known (events.py names the
# log's start or a gap where that is the cause).
NOT_FINITE = "not a finite number: the readings could not give it"


def finite(report: dict[str, Any]) -> dict[str, Any]:
    """``report`` with only numbers a JSON reader takes; changed in place and returned.

    A non-finite float (NaN, inf: a figure the readings could not give) becomes null and
    the report says where: an event's figure is listed in the event's ``unestimated``
    (``figures`` and ``reason``), any other in the log's ``warnings``. numpy scalars become
    Python numbers."""
    notes: list[str] = []

    def plain(value: Any, where: str, missing: list[str] | None) -> Any:
        if type(value).__module__ == "numpy" and getattr(value, "ndim", None) == 0:
            value = value.item()  # a numpy scalar
        if isinstance(value, float) and not math.isfinite(value):
            if missing is not None:
                missing.append(where.rsplit(".", 1)[-1])
            else:
                notes.append(f"{where} is not a finite number ({value}); reported as null")
            return None
        if isinstance(value, dict):
            return {k: plain(v, f"{where}.{k}", missing) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v, where, missing) for v in value]
        return value

    for key in list(report):
        if key in ("faults", "alarms") and isinstance(report[key], list):
            for ev in report[key]:
                missing: list[str] = []
                for k in list(ev):
                    if k != "unestimated":
                        ev[k] = plain(ev[k], k, missing)
                if missing:
                    known = ev.setdefault("unestimated", {"figures": [], "reason": NOT_FINITE})
                    known["figures"] = list(dict.fromkeys([*known.get("figures", []), *missing]))
        elif key == "joints" and isinstance(report[key], list):
            report[key] = [
                {k: plain(v, f"{j.get('joint', '?')}'s {k}", None) for k, v in j.items()}
                for j in report[key]
            ]
        elif key != "warnings":
            report[key] = plain(report[key], f"the log's {key}", None)
    if notes:
        report["warnings"] = [*report.get("warnings", []), *notes]
    return report


def checked(report: dict[str, Any], fmt: str) -> dict[str, Any]:
    """``report`` as it can be written in ``fmt`` (:func:`finite`), or, when it still cannot
    be rendered, that log's error report saying why: one log's report never costs the others
    theirs. The replacement is made in place, so that a list holding the report (the
    command's, for the exit status) holds the error."""
    try:
        finite(report)
        _RENDERERS[fmt]([report])
    except Exception as err:
        from tdofdi_cli.detect import error_report

        text = str(err).strip().splitlines()[0] if str(err).strip() else ""
        why = f"{type(err).__name__}: {text}" if text else type(err).__name__
        failed = error_report(str(report.get("log")), f"its report could not be written ({why})")
        report.clear()
        report.update(failed)
    return report


def render_jsonl(reports: list[dict[str, Any]]) -> str:
    return "".join(json.dumps(r, allow_nan=False) + "\n" for r in reports)


def render_json(reports: list[dict[str, Any]]) -> str:
    return json.dumps(reports, indent=2, allow_nan=False) + "\n"


def _cell(value: Any) -> Any:
    if isinstance(value, list):
        return " ".join(str(v) for v in value)
    return "" if value is None else value


def csv_rows(reports: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per fault and per alarm (``kind`` fault or alarm) with every field the event
    has, plus its log's fields and the peak over the bound of its joint; a log without
    events (healthy, or an error) one row with ``kind`` empty. ``warnings`` joined by " | "."""
    rows: list[dict[str, Any]] = []
    for r in reports:
        base = {k: r.get(k) for k in ("log", "status", "error", *_LOG_FIELDS)}
        base["warnings"] = " | ".join(r.get("warnings", []))
        peaks = {j["joint"]: j.get("peak_over_threshold") for j in r.get("joints", [])}
        events = [("fault", f) for f in r.get("faults", [])]
        events += [("alarm", a) for a in r.get("alarms", [])]
        if not events:
            rows.append({**base, "kind": ""})
        for kind, ev in events:
            rows.append({**base, **ev, "kind": kind, "peak_over_threshold": peaks.get(ev["joint"])})
    return [{k: _cell(v) for k, v in row.items()} for row in rows]


def render_csv(reports: list[dict[str, Any]]) -> str:
    """:func:`csv_rows` as CSV: :data:`CSV_FIELDS`, then any other field in the rows."""
    rows = csv_rows(reports)
    extra = sorted({k for row in rows for k in row} - set(CSV_FIELDS))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS + extra, lineterminator="\n", restval="")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def _number(x: float) -> str:
    """Three significant digits, trailing zeros kept: +3.00, +0.938, +15.8, +211, +1235."""
    if abs(x) >= 100:
        return f"{x:+.0f}"
    return f"{x:+#.3g}"


def format_size(size: float | None, unit: str) -> str:
    """A fault size for people, three significant digits: positions in mrad (µrad below
    10 µrad, rad from 1 rad), torques in N m; a size that could not be estimated (null) says
    so."""
    if size is None:
        return "size not estimated"
    if unit == "rad":
        if abs(size) < 1e-5:
            return f"{_number(size * 1e6)} µrad"
        if abs(size) >= 1.0:
            return f"{_number(size)} rad"
        return f"{_number(size * 1e3)} mrad"
    return f"{_number(size)} {unit}"


def figures(ev: dict[str, Any]) -> str:
    """What an event's mode needs, in words: a bias or offset its size, a drift its rate and
    the error it reached, a scale or null fault its ratio, a ramp its level and rise time, a
    frozen reading where it stuck;
    its end when it ended within the log. A figure that could not be estimated (null) is
    left out, the size said to be."""
    mode = ev.get("mode")
    size = format_size(ev.get("size"), ev["unit"])

    def known(key: str) -> bool:
        return ev.get(key) is not None

    if mode == "drift" and known("rate"):
        text = f"{_number(ev['rate'])} rad/s, {size} at the end"
    elif mode in ("scale", "null") and known("ratio"):
        text = f"ratio {ev['ratio']:.2f} ({size})"
    elif mode == "ramp" and known("rise_time"):
        text = f"{size} reached over {ev['rise_time']:.2f} s"
    elif mode == "freeze" and known("frozen_at"):
        text = f"stuck at {ev['frozen_at']:.4f} rad, {size} off"
    elif ev.get("alternative") == "scale" and known("ratio"):
        text = f"{size} (or scale, ratio {ev['ratio']:.2f})"
    else:
        text = size
    if known("end_offset"):
        text += f", ends {ev['end_offset']:.3f} s"
    return text


def headline(r: dict[str, Any]) -> str:
    """``LOG: STATUS`` and, for a fault, the first one in words."""
    head = f"{r['log']}: {r['status'].upper()}"
    if r["status"] == "fault":
        f = r["faults"][0]
        mode = f" ({f['mode']})" if f.get("mode") else ""
        when = f" ({f['onset_iso']})" if "onset_iso" in f else ""
        head += (
            f" — {f['type']} fault{mode} on {f['joint']} at {f['onset_offset']:.3f} s{when}, "
            f"{figures(f)}"
        )
        if len(r["faults"]) > 1:
            head += f" (+{len(r['faults']) - 1} more)"
    return head


def _cells(j: dict[str, Any], ev: dict[str, Any] | None, iso: bool) -> tuple[str, ...]:
    p = j.get("peak_over_threshold", 0.0)
    peak = "" if p is None else f"{p:.0f}" if p >= 100 else f"{p:.2f}"
    if ev is None:
        return (j["joint"], j["status"], "", "", "", *([""] if iso else []), "", peak)
    if j["status"] == "fault":
        typ = ev["type"]
    else:
        typ = f"caused by {ev.get('caused_by', '?')}"
    return (
        j["joint"],
        j["status"],
        typ,
        ev.get("mode", ""),
        f"{ev['onset_offset']:.4f}",
        *([ev.get("onset_iso", "")] if iso else []),
        figures(ev),
        peak,
    )


def render_table(reports: list[dict[str, Any]]) -> str:
    """Per log: a headline, one row per joint (status, fault type or the joint whose fault
    caused the alarm, onset in s after the log's first sample, size, peak of the residual
    over its bound), then the log's warnings; with several logs a count at the end."""
    out: list[str] = []
    for r in reports:
        out.append(headline(r))
        if r["status"] == "error":
            out += [f"  error: {r.get('error', '')}", ""]
            continue
        out.append(
            f"  {r['samples']} samples, T = {r['sample_time'] * 1e3:.4g} ms, "
            f"{r.get('duration', 0.0):.2f} s"
            + (
                f", from {iso_sample(r['start_time'], r['sample_time'])}"
                if is_absolute(r.get("start_time"))
                else ""
            )
        )
        first: dict[str, dict] = {}
        for ev in r["faults"] + r["alarms"]:
            first.setdefault(ev["joint"], ev)
        iso = any("onset_iso" in ev for ev in first.values())
        rows: list[tuple[str, ...]] = [
            ("joint", "status", "type", "mode", "onset [s]", *(["onset (UTC)"] if iso else []),
             "size", "peak/bound"),
        ]  # fmt: skip
        for j in r["joints"]:
            rows.append(_cells(j, first.get(j["joint"]), iso))
        widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
        for row in rows:
            out.append("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        for w in r["warnings"]:
            out.append(f"  warning: {w}")
        out.append("")
    if len(reports) > 1:
        counts = {s: sum(r["status"] == s for r in reports) for s in ("healthy", "fault", "error")}
        out.append(f"{len(reports)} logs: " + ", ".join(f"{v} {k}" for k, v in counts.items()))
        out.append("")
    return "\n".join(out)


def render_stream(reports: Iterable[dict[str, Any]], fmt: str) -> Iterator[str]:
    """The report text piece by piece, each log's as soon as its report arrives (``jsonl``,
    ``table``; ``json`` is one array and ``csv`` one table of every field: they wait for all):
    a long sweep shows its progress, and an interrupted one keeps the logs already done. The
    pieces joined are :func:`render`'s text. Each report is :func:`checked` first."""
    if fmt in ("json", "csv"):  # csv: its columns are every field any event carries
        yield render(list(reports), fmt)
        return
    done: list[dict[str, Any]] = []
    for r in reports:
        checked(r, fmt)
        if fmt == "jsonl":
            yield render_jsonl([r])
        else:
            yield ("\n" if done else "") + render_table([r])
        done.append(r)
    if fmt == "table" and len(done) > 1:
        yield "\n" + render_table(done).rsplit("\n\n", 1)[1]


def render(reports: list[dict[str, Any]], fmt: str) -> str:
    """The reports as text in ``fmt``, each :func:`checked` first."""
    return _RENDERERS[fmt]([checked(r, fmt) for r in reports])


_RENDERERS: dict[str, Callable[[list[dict[str, Any]]], str]] = {
    "jsonl": render_jsonl,
    "json": render_json,
    "csv": render_csv,
    "table": render_table,
}
