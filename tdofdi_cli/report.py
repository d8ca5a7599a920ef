"""Rendering detection reports: jsonl, json, csv (one row per fault) and a terminal table.

The machine formats are stable (INTERFACE.md); the table is for people.
"""

from __future__ import annotations

import csv
import io
import json
from typing import Any

FORMATS = ("table", "json", "jsonl", "csv")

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
]


def render_jsonl(reports: list[dict[str, Any]]) -> str:
    return "".join(json.dumps(r, allow_nan=False) + "\n" for r in reports)


def render_json(reports: list[dict[str, Any]]) -> str:
    return json.dumps(reports, indent=2, allow_nan=False) + "\n"


def render_csv(reports: list[dict[str, Any]]) -> str:
    """One row per fault; a healthy log or an error gets one row with empty fault fields."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, lineterminator="\n")
    w.writeheader()
    for r in reports:
        base = {"log": r["log"], "status": r["status"], "error": r.get("error", "")}
        if not r["faults"]:
            w.writerow(base)
        for f in r["faults"]:
            w.writerow(
                {
                    **base,
                    **{k: f[k] for k in CSV_FIELDS if k in f and k != "components"},
                    "components": " ".join(f["components"]),
                }
            )
    return buf.getvalue()


def _fmt_size(size: float, unit: str) -> str:
    if unit == "rad":
        return f"{size * 1e3:+.3g} mrad"
    return f"{size:+.3g} {unit}"


def render_table(reports: list[dict[str, Any]]) -> str:
    """Per log: a header line, one row per joint (status, type, onset, size, peak/threshold),
    then the log's warnings."""
    out: list[str] = []
    for r in reports:
        head = f"{r['log']}: {r['status'].upper()}"
        if r["status"] == "error":
            out += [head, f"  error: {r.get('error', '')}", ""]
            continue
        head += f"  ({r['samples']} samples, T = {r['sample_time'] * 1e3:.4g} ms)"
        out.append(head)
        events = {f["joint"]: f for f in r["faults"]}
        first_alarm: dict[str, dict] = {}
        for a in r["alarms"]:
            first_alarm.setdefault(a["joint"], a)
        rows = [("joint", "status", "type", "onset [s]", "size", "peak/thr")]
        for j in r["joints"]:
            ev = events.get(j["joint"]) or first_alarm.get(j["joint"])
            if ev is None:
                rows.append(
                    (j["joint"], j["status"], "", "", "", f"{j.get('peak_over_threshold', 0):.2f}")
                )
                continue
            typ = (
                ev["type"] if j["status"] == "fault" else f"({ev['type']} on {ev.get('caused_by')})"
            )
            rows.append(
                (
                    j["joint"],
                    j["status"],
                    typ,
                    f"{ev['onset_offset']:.4f}",
                    _fmt_size(ev["size"], ev["unit"]),
                    f"{j.get('peak_over_threshold', 0):.2f}",
                )
            )
        widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
        for row in rows:
            out.append("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        for w in r["warnings"]:
            out.append(f"  warning: {w}")
        out.append("")
    return "\n".join(out)


def render(reports: list[dict[str, Any]], fmt: str) -> str:
    return {"jsonl": render_jsonl, "json": render_json, "csv": render_csv, "table": render_table}[
        fmt
    ](reports)
