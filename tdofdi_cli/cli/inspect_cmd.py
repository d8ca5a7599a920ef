"""``tdofdi inspect``: what a log holds, what is wrong with it, what the observer would use."""

from __future__ import annotations

import json
from typing import Any

import click

from tdofdi_cli.cli.common import warn
from tdofdi_cli.cli.options import (
    SettingsCommand,
    config_option,
    pop_settings,
    scope_options,
    verbosity_options,
)
from tdofdi_cli.settings import LOG, MODEL
from tdofdi_cli.wallclock import human_bytes, plural


@click.command("inspect", cls=SettingsCommand)
@click.argument("log", type=str)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json"]),
    default="table",
    help="table (default): for people; json: one stable object on stdout (keys below).",
)
@config_option
@scope_options(MODEL, LOG, only=("sample_time",))
@verbosity_options
def command(log: str, fmt: str, **kwargs: Any) -> None:
    """Describe LOG (a path, or - for a CSV log on stdin), or a thresholds file.

    What the file says about itself, as mcap info and ros2 bag info show it: size, storage
    (mcap, ros1, sqlite3; format version, writing library and profile, ROS distribution),
    storage files, compression and chunks, start and end (ISO 8601 UTC dates when the times
    are absolute), duration, message counts per topic; for CSV rows, columns, layout and time
    unit. Then what tdofdi makes of it: format; topics (type, message count, rate); joints
    found; duration; sample-time estimate; timestamp jitter; repeated samples, skipped
    samples, gaps, out-of-order stamps, NaN rows; damage (truncated or damaged files); and
    the signals the observer would use (position topic, commanded-torque topic and field,
    time source, pairing).

    \b
    --format json keys: log, format, size_bytes, topics[{topic, type, encoding, messages,
    rate_hz, joint_names}], joints{requested, used, source, found, missing}, usable, error,
    signals, samples{rows, kept}, start_time, duration, sample_time, sample_time_source,
    jitter{step_min_ms, step_median_ms, step_max_ms, std_ms, max_abs_ms, clean_clock},
    placement, pairing{rule, clock, log_time_offset_ms, command_lag_ms, one_command,
    no_command, several_commands} (topic logs), logging{steps, mean_step, max_step},
    defects{nan_rows, out_of_order, repeated_stamps, repeated_positions, skips,
    skipped_samples, gaps, gap_samples, missing_commands, undecodable_messages, segments},
    damage{damaged, error, bytes_total, bytes_read, messages_read, messages_lost}, warnings,
    end_time, start_iso, end_iso, container{storage, version, library, profile, compression,
    chunks, attachments, metadata_records, files, ros_distro, start_time, end_time, start_iso,
    end_iso, duration, messages, rows, columns, column_names, layout, time_column, time_unit}.
    When the model's joints are not in the log, the log's own joints are analysed
    (joints.source = "log") and usable is false.

    CSV layouts: the INTERFACE convention (time, pos.<joint>, tau.<joint>, vel.<joint>), UR
    RTDE recordings (timestamp, actual_q_<i>, target_moment_<i>, actual_qd_<i>; 0-based,
    model order), or any layout through --columns ROLE=NAME,... (ROLE time, pos, tau, vel,
    time_unit; pos/tau/vel patterns use {joint}, {i} (0-based) or {n} (1-based), e.g.
    --columns time=stamp,time_unit=ns,pos=q{n},tau=u{n}). A CSV log may be gzip-compressed
    (recognised by its content, whatever its name: log.csv.gz, or on stdin).

    Topic logs: positions from the sensor_msgs/JointState topic whose names cover the joints
    (matched by name in every message); the commanded torque from a std_msgs/Float64MultiArray
    (data[i] is joint i of --joints, or of the model's order without it), the effort of a
    desired/command JointState topic, or control_msgs/JointTrajectoryControllerState
    output.effort. The measured effort of the position topic is used only when
    --torque-topic names it. Each sample takes the first command at or after it (--torque-
    pairing next) or the last one before it (previous).

    A thresholds file (recognised by its content, whatever its name) is described instead:
    model, joints, sample time, observer and detector options, calibration method and margin,
    the bounds of every component, the calibration logs and the leave-one-out check with the
    false-alarm rate it implies. --format json keys: file, format ("thresholds"), version,
    tool_version, created, size_bytes, model, joints, sample_time, observer, detector,
    calibration{method, margin, quantile}, bounds[{component, unit, lower, upper, floor}],
    calibration_logs[{log, samples, sample_time, duration}], samples, still_joints,
    leave_one_out, false_alarms{alarms, logs, logs_with_alarms, duration, rate_per_hour,
    rate_upper_95_per_hour} (null without a leave-one-out check).

    Exit status: 0 the log was read (even with defects), 2 it could not be read at all.
    """
    from tdofdi_cli.inspect_thresholds import describe_thresholds, looks_like_thresholds
    from tdofdi_cli.logs import ReadOptions, inspect_log
    from tdofdi_cli.model import NominalModel

    if looks_like_thresholds(log):
        described = describe_thresholds(log)
        if fmt == "json":
            click.echo(json.dumps(described, indent=2))
        else:
            click.echo(render_thresholds(described), nl=False)
        return
    settings = pop_settings(kwargs)
    # The joints the other commands would read (the default model's too): inspect's "usable"
    # is what residuals, calibrate and detect would find.
    joints = settings.joints or NominalModel.load(robot=settings.robot, urdf=settings.urdf).joints
    report = inspect_log(log, joints, ReadOptions.from_settings(settings))
    if fmt == "json":
        click.echo(json.dumps(report, indent=2, default=_plain))
        return
    for w in report["warnings"]:
        warn(f"{log}: {w}")
    click.echo(render_table(report), nl=False)


def _plain(x: Any) -> Any:
    import numpy as np

    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def render_table(r: dict[str, Any]) -> str:
    """The human form of an inspect report."""
    lines = [f"log          {r['log']}", f"format       {r['format']}"]
    lines += container_lines(r.get("container"), r["size_bytes"])
    if r["topics"]:
        lines.append("topics")
        width = max(len(t["topic"]) for t in r["topics"])
        tw = max(len(t["type"]) for t in r["topics"])
        for t in r["topics"]:
            rate = f"{t['rate_hz']:.4g} Hz" if t["rate_hz"] else "-"
            count = plural(t["messages"], "msg")
            lines.append(
                f"  {t['topic']:<{width}}  {t['type']:<{tw}}  {count:>14}  {rate:>10}  "
                f"{t['encoding']}"
            )
    j = r["joints"]
    if j["used"]:
        src = ""
        if j["source"] == "log" and j["requested"]:
            src = "  (the log's own: the model's joints are not all there)"
        lines.append(f"joints       {', '.join(j['used'])}{src}")
    if j["missing"]:
        lines.append(f"missing      {', '.join(j['missing'])}")
    lines.append(f"usable       {'yes' if r['usable'] else 'no'}")
    if r["error"]:
        lines.append(f"problem      {r['error']}")
    if r["signals"]:
        for key, val in r["signals"].items():
            if val is None:
                continue
            if isinstance(val, dict):
                val = " ".join(str(v) for v in val.values())
            lines.append(f"  {key:<11}{val}")
    if r["sample_time"]:
        rows = r["samples"]["rows"]
        of = f" of {plural(rows, 'row')}" if rows is not None else ""
        lines.append(
            f"samples      {plural(r['samples']['kept'], 'sample')}{of}, {r['duration']:.4g} s"
        )
        lines.append(f"sample time  {r['sample_time'] * 1e3:.6g} ms ({r['sample_time_source']})")
    if r.get("steps"):
        st = r["steps"]
        lines.append(
            f"steps        median {st['median_ms']:.4g} ms, quartiles {st['p25_ms']:.4g}-"
            f"{st['p75_ms']:.4g} ms (spread {st['spread_ms']:.3g} ms)"
        )
    if r["jitter"]:
        jt = r["jitter"]
        lines.append(
            f"jitter       steps {jt['step_min_ms']:.3g} .. {jt['step_max_ms']:.3g} ms, median "
            f"{jt['step_median_ms']:.4g} ms, std {jt['std_ms']:.3g} ms, clock "
            f"{'clean' if jt['clean_clock'] else 'jittery'}; placed by {r['placement']}"
        )
    if r.get("pairing"):
        p = r["pairing"]
        how = ""
        if "log_time_offset_ms" in p:
            how = (
                f" (command log times minus {p['log_time_offset_ms']:.4g} ms; commands "
                f"{p['command_lag_ms']:+.3g} ms after their sample)"
            )
        lines.append(
            f"pairing      {p['rule']} command on {p['clock']}{how}: {p['one_command']} samples "
            f"with exactly one command, {p['no_command']} without, {p['several_commands']} "
            "with several"
        )
    if r.get("logging") and r["logging"].get("max_step", 1) > 1:
        lg = r["logging"]
        lines.append(
            f"logging      every {'-or-'.join(map(str, lg['steps']))} controller periods "
            f"(mean {lg['mean_step']:.3g})"
        )
    if r["defects"]:
        d = r["defects"]
        lines.append(
            f"defects      repeats {d.get('repeated_positions', 0)} (positions) + "
            f"{d.get('repeated_stamps', 0)} (stamps), skips {d.get('skips', 0)} "
            f"({plural(d.get('skipped_samples', 0), 'sample')}), gaps {d.get('gaps', 0)}, "
            f"out of order "
            f"{d.get('out_of_order', 0)}, NaN rows {d.get('nan_rows', 0)}, missing commands "
            f"{d.get('missing_commands', 0)}, segments {d.get('segments', 1)}"
        )
    dmg = r["damage"]
    if dmg["damaged"]:
        lost = f", {plural(dmg['messages_lost'], 'message')} lost" if dmg["messages_lost"] else ""
        lines.append(
            f"damage       {dmg['error']}; read {dmg['bytes_read']} of {dmg['bytes_total']} "
            f"bytes{lost}"
        )
    else:
        lines.append("damage       none")
    return "\n".join(lines) + "\n"


def _when(t: float | None, iso: str | None) -> str:
    if t is None:
        return "-"
    return f"{iso} ({t:.3f} s since the epoch)" if iso else f"{t:.6g} s (relative clock)"


def container_lines(c: dict | None, size: int | None) -> list[str]:
    """The ``mcap info`` / ``ros2 bag info`` part of the table: what the file says."""
    lines = []
    if size is not None:
        lines.append(f"size         {human_bytes(size)} ({plural(size, 'byte')})")
    if not c:
        return lines
    if c["storage"] != "csv":
        parts = [c["storage"]]
        if c["version"] is not None:
            parts.append(f"version {c['version']}")
        if c["profile"]:
            parts.append(f"profile {c['profile']}")
        if c["library"]:
            parts.append(f"library {c['library']}")
        if c["ros_distro"]:
            parts.append(f"ROS {c['ros_distro']}")
        lines.append(f"storage      {', '.join(parts)}")
        if c["files"]:
            lines.append(f"files        {', '.join(c['files'])}")
        chunks = f" ({plural(c['chunks'], 'chunk')})" if c["chunks"] else ""
        lines.append(f"compression  {c['compression']}{chunks}")
    else:
        names = c["column_names"] or []
        shown = ", ".join(names[:4]) + (", ..." if len(names) > 4 else "")
        lines.append(
            f"rows         {plural(c['rows'] or 0, 'row')}, {plural(c['columns'] or 0, 'column')}"
            f" ({shown})"
        )
        unit = f" in {c['time_unit']}" if c["time_unit"] else ""
        lines.append(f"layout       {c['layout']}, time from {c['time_column']}{unit}")
    if c["start_time"] is not None:
        lines.append(f"start        {_when(c['start_time'], c['start_iso'])}")
        lines.append(f"end          {_when(c['end_time'], c['end_iso'])}")
        lines.append(f"duration     {c['duration']:.6g} s")
    if c["messages"] is not None:
        extra = []
        if c["attachments"]:
            extra.append(plural(c["attachments"], "attachment"))
        if c["metadata_records"]:
            extra.append(plural(c["metadata_records"], "metadata record"))
        lines.append(f"messages     {', '.join([str(c['messages']), *extra])}")
    return lines


def _bound(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    if unit == "rad":
        if abs(value) < 1e-3:
            return f"{value * 1e6:+.3g} µrad"
        return f"{value * 1e3:+.3g} mrad"
    return f"{value:+.3g} {unit}"


def render_thresholds(r: dict) -> str:
    """The human form of a thresholds file's inspect report."""
    model = r["model"] or {}
    where = f", URDF {model['urdf']}" if model.get("urdf") else ""
    lines = [
        f"thresholds   {r['file']}",
        f"format       tdofdi thresholds version {r['version']}, written by tdofdi "
        f"{r['tool_version'] or '?'} on {r['created'] or '?'}",
        f"size         {human_bytes(r['size_bytes'])}",
        f"model        {model.get('name')}{where} (hash {model.get('hash')})",
        f"joints       {', '.join(r['joints'])}",
        f"sample time  {r['sample_time'] * 1e3:.6g} ms",
    ]
    for name in ("observer", "detector"):
        opts = r[name] or {}
        shown = ", ".join(f"{k.replace('_', ' ')} {_option(v)}" for k, v in opts.items())
        lines.append(f"{name:<12} {shown}")
    cal = r["calibration"]
    quantile = f", quantile {cal['quantile']}" if cal["quantile"] is not None else ""
    lines.append(f"calibration  {cal['method']}, margin {cal['margin']:g}{quantile}")
    lines.append("bounds")
    width = max(len(b["component"]) for b in r["bounds"])
    lines.append(f"  {'component':<{width}}  {'lower':>13}  {'upper':>13}  {'floor':>13}")
    for b in r["bounds"]:
        floor = "-" if b["floor"] is None else _bound(b["floor"], b["unit"]).lstrip("+")
        lines.append(
            f"  {b['component']:<{width}}  {_bound(b['lower'], b['unit']):>13}  "
            f"{_bound(b['upper'], b['unit']):>13}  {floor:>13}"
        )
    logs = r["calibration_logs"]
    total = sum(entry["duration"] or 0.0 for entry in logs)
    lines.append(
        f"calibrated   on {plural(len(logs), 'log')}, {plural(r['samples'] or 0, 'sample')}, "
        f"{total:.4g} s"
    )
    loo = {entry.get("log"): entry for entry in r["leave_one_out"]}
    width = max((len(str(entry["log"])) for entry in logs), default=0)
    for entry in logs:
        held = loo.get(entry["log"])
        check = ""
        if held is not None:
            check = (
                f"  leave-one-out: {plural(int(held.get('alarms') or 0), 'alarm')}"
                f" (peak/bound {held.get('peak_over_threshold', float('nan')):.2f})"
            )
        duration = "-" if entry["duration"] is None else f"{entry['duration']:.4g} s"
        lines.append(f"  {entry['log']:<{width}}  {duration:>9}{check}")
    fa = r["false_alarms"]
    if fa is None:
        lines.append("false alarms not estimated (one calibration log: no leave-one-out check)")
    else:
        rate = ""
        if fa["rate_per_hour"] is not None:
            rate = (
                f": {fa['rate_per_hour']:.3g} per hour, at most "
                f"{fa['rate_upper_95_per_hour']:.3g} per hour (95 %)"
            )
        span = "" if fa["duration"] is None else f" in {fa['duration']:.4g} s of held-out runs"
        lines.append(
            f"false alarms {plural(fa['alarms'], 'alarm')}{span} "
            f"({fa['logs_with_alarms']} of {plural(fa['logs'], 'log')}){rate}"
        )
    return "\n".join(lines) + "\n"


def _option(value: object) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, list):
        return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return str(value)
