"""Log readers: every supported file becomes a :class:`JointLog`.

``read_log`` is the one entry point the commands use; ``inspect_log`` describes a log (the
``tdofdi inspect`` report). The format is recognised from the content (:mod:`.detect`):

- CSV text (:mod:`.csvlog`): the INTERFACE convention, UR RTDE recordings, or any layout
  through a column mapping (``columns=``);
- MCAP (:mod:`.mcaplog`) with ROS 2 (CDR), ROS 1 or JSON encoded channels;
- ROS 1 bags, ROS 2 bag folders (sqlite3 or mcap storage) and bare ``.db3`` files
  (:mod:`.bags`).

Signals of topic-based logs are selected and paired as :mod:`.topics` describes; log defects
are handled as :mod:`.defects` describes.
"""

from __future__ import annotations

import logging
import os
from contextlib import nullcontext
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.options import ReadOptions
from tdofdi_cli.logs.remote import url_aware
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.wallclock import iso_or_none, plural

if TYPE_CHECKING:
    from tdofdi_cli.logs.topics import TopicLog
    from tdofdi_cli.logs.topicstream import TopicPlan

_log = logging.getLogger(__name__)

__all__ = ["JointLog", "ReadOptions", "read_log", "inspect_log"]


def _read_topics(
    path: str,
    fmt: str,
    only_topics: set[str] | None,
    effort_topics: set[str] | None = None,
    track: tuple[str, ...] | None = None,
) -> TopicLog:
    """The topics of a topic-based log (``track``: their values not kept, :func:`scan`)."""
    from tdofdi_cli.logs.source import as_file
    from tdofdi_cli.logs.topics import Damage, TopicLog, scan
    from tdofdi_cli.logs.topicstream import open_source

    damage = Damage()
    # bags and SQLite need a real file: a stream's bytes go to a temporary one
    with as_file(path, f".{fmt}") if fmt in ("bag", "db3") else nullcontext(path) as real:
        topics = scan(open_source(real, fmt, damage), only_topics, effort_topics, damage, track)
    return TopicLog(topics, damage)


def topic_filter(
    position_topic: str | None, torque_topic: str | None
) -> tuple[set[str] | None, set[str] | None]:
    """The topics to decode (None: every readable one) and those whose JointState effort
    is kept, for ``--position-topic`` / ``--torque-topic``."""
    only = (
        {t for t in (position_topic, torque_topic) if t}
        if position_topic and torque_topic
        else None
    )
    return only, {torque_topic} if torque_topic else None


def _topic_joint_log(
    tlog: TopicLog,
    path: str,
    fmt: str,
    joints: tuple[str, ...],
    options: ReadOptions,
    consume: bool = False,
    plan: TopicPlan | None = None,
) -> JointLog:
    """The JointLog of a topic-based log's topics (``plan``: streamed, :mod:`.topicstream`)."""
    from tdofdi_cli.logs.defects import condition
    from tdofdi_cli.logs.plausible import screen
    from tdofdi_cli.logs.topics import build_samples, damage_warning, select_signals

    o = options
    lost = damage_warning(tlog.topics, tlog.damage)
    try:
        pos, tq, notes, picks = select_signals(
            tlog.topics, joints, o.position_topic, o.torque_topic, path
        )
        if plan is None:
            raw = build_samples(
                pos,
                tq,
                joints,
                o.time_source,
                o.torque_pairing,
                consume,
                want_velocity=o.want_velocity,
            )
        else:
            raw = plan.samples(pos, tq)
        errors = [
            f"{plural(td.errors, 'message')} on {td.channel.topic} could not be decoded "
            f"({td.first_error})"
            for td in (pos, tq)
            if td.errors
        ]
        # An unambiguous pick is not a warning: it is in the signals (inspect) and at -v.
        for line in picks:
            _log.info("%s: %s", path, line)
        raw.signals["picked"] = picks
        raw.warnings = notes + ([lost] if lost else []) + errors + raw.warnings
        raw.defects["undecodable_messages"] = sum(
            td.errors for td in {id(pos): pos, id(tq): tq}.values()
        )
        if plan is None:
            log = condition(
                screen(raw, path, joints), path, fmt, joints, o.sample_time, o.want_velocity
            )
        else:
            log = plan.log(raw)
    except BadLog as err:
        if lost:  # the cause first: the damage, then what is missing from what remains
            detail = str(err).removeprefix(f"{path}: ")
            raise BadLog(f"{path}: {lost}; nothing usable remains ({detail})") from err
        raise
    log.defects["damage"] = _damage_dict(tlog)
    return log


def _damage_dict(tlog: TopicLog) -> dict[str, Any]:
    d = tlog.damage
    got = sum(td.count for td in tlog.topics.values())
    lost = None
    if d.expected_messages is not None and d.damaged:
        lost = max(0, d.expected_messages - got)
    return {
        "damaged": d.damaged,
        "error": d.error,
        "bytes_total": d.bytes_total,
        "bytes_read": (d.bytes_read or None) if d.damaged else d.bytes_total,
        "messages_read": got,
        "messages_lost": lost,
    }


@url_aware
def read_log(
    path: str,
    joints: tuple[str, ...],
    options: ReadOptions | None = None,
    *,
    stream: bool = False,
    **changes: Any,
) -> JointLog:
    """Read the log at ``path`` (``-``: a CSV log on stdin) for ``joints`` (model order), with
    ``options`` (default: the settings table's defaults), ``changes`` (fields of
    :class:`ReadOptions` by name: ``want_velocity=True``, ...) replacing some of them.

    ``stream``: a CSV file whose text (gzip: decompressed, :func:`.csvlog.text_size`) is
    ``csvlog.CHUNKED_BYTES`` or more, an MCAP file or bag of
    ``topicstream.STREAMED_BYTES`` or more, is read for its time base only, its values then
    block by block (:class:`.stream.StreamedLog`, :mod:`tdofdi_cli.blocks`), where its time
    base allows (:mod:`.stream`, :mod:`.topicstream`); otherwise, and for every other log
    (stdin too), the whole log is read.

    Warnings (what was picked, defects found, damage) are in ``JointLog.warnings``, counts in
    ``JointLog.defects``, the signals used in ``JointLog.signals``.
    """
    from tdofdi_cli.logs import topicstream
    from tdofdi_cli.logs.detect import sniff
    from tdofdi_cli.logs.source import is_stream

    o = replace(options or ReadOptions(), **changes)
    joints = tuple(joints)
    fmt = sniff(path)
    if fmt == "csv":
        from tdofdi_cli.logs.csvlog import CHUNKED_BYTES, read_csv_samples, text_size
        from tdofdi_cli.logs.defects import condition
        from tdofdi_cli.logs.plausible import screen

        if stream and not is_stream(path) and text_size(path) >= CHUNKED_BYTES:
            from tdofdi_cli.logs.stream import read_streamed

            streamed = read_streamed(
                path, joints, o.sample_time, o.want_velocity, o.columns, o.time_unit
            )
            if streamed is not None:
                return streamed
            _log.info("%s: read whole (its time base needs its values)", path)

        raw, layout = read_csv_samples(path, joints, o)
        raw = screen(raw, path, joints)
        return condition(raw, path, layout, joints, o.sample_time, o.want_velocity)
    only, effort = topic_filter(o.position_topic, o.torque_topic)
    if stream and not is_stream(path) and (_size(path) or 0) >= topicstream.STREAMED_BYTES:
        tlog = _read_topics(path, fmt, only, effort, track=joints)  # no values kept
        plan = topicstream.TopicPlan(
            path,
            fmt,
            joints,
            o.sample_time,
            o.want_velocity,
            o.time_source,
            o.torque_pairing,
            effort,
        )
        try:
            return _topic_joint_log(tlog, path, fmt, joints, o, plan=plan)
        except topicstream.Unstreamable:
            _log.info("%s: read whole (its time base needs its values)", path)
        del tlog, plan
    tlog = _read_topics(path, fmt, only, effort)
    return _topic_joint_log(tlog, path, fmt, joints, o, consume=True)


def _csv_joints(path: str) -> tuple[str, ...]:
    from tdofdi_cli.logs.csvlog import csv_source, header_names

    try:
        names, _ = header_names(csv_source(path))
    except BadLog as err:  # the header reader does not know the path
        raise BadLog(f"{path}: {err}") from err
    if "actual_q_0" in names:
        n = sum(1 for c in names if c.startswith("actual_q_"))
        return tuple(f"joint{i}" for i in range(n))
    return tuple(c[4:] for c in names if c.startswith("pos."))


@url_aware
def inspect_log(
    path: str,
    joints: tuple[str, ...] | None = None,
    options: ReadOptions | None = None,
    **changes: Any,
) -> dict[str, Any]:
    """Describe a log: the ``tdofdi inspect --format json`` object (keys below), read with
    ``options`` and ``changes`` as :func:`read_log` reads it, without its velocities.

    ``log``, ``format``, ``size_bytes``; ``topics`` (topic, type, encoding, messages, rate_hz,
    joint_names of JointState topics; empty for CSV); ``joints`` (``requested``: the model's
    joints or None, ``used``: the joints analysed, ``source``: ``model`` or ``log`` when the
    model's joints are not in the log and the log's own were analysed instead, ``found`` /
    ``missing`` of the requested ones); ``usable`` (the observer can run on the log with the
    requested joints) and ``error`` (why not); ``signals`` (position, torque, time, pairing,
    velocity); ``samples`` (rows read, samples kept); ``start_time``, ``duration`` (s);
    ``sample_time`` (s) and ``sample_time_source`` (``given`` / ``estimated``); ``jitter``
    (step_min_ms, step_median_ms, step_max_ms, std_ms, max_abs_ms, clean_clock);
    ``placement`` (``timestamps`` / ``velocities``); ``pairing`` (topic logs: ``rule``,
    ``clock``, for unstamped commands ``log_time_offset_ms`` and ``command_lag_ms``,
    ``one_command``, ``no_command``, ``several_commands``: samples with exactly one, no,
    several commands in their interval; None for CSV); ``logging`` (``steps``: the logger's
    pattern of controller periods between samples, ``mean_step``, ``max_step``: the longest
    step that is not data loss); ``defects`` (nan_rows, out_of_order,
    repeated_stamps, repeated_positions, skips, skipped_samples, gaps, gap_samples,
    missing_commands, undecodable_messages, segments); ``damage`` (damaged, error,
    bytes_total, bytes_read, messages_read, messages_lost); ``warnings``; ``end_time`` (log
    time of the last sample), ``start_iso`` / ``end_iso`` (ISO 8601 UTC when the log's time is
    absolute, else None); ``container``: what the file says about itself, as ``mcap info`` /
    ``ros2 bag info`` show it (storage, version, library, profile, compression, chunks,
    attachments, metadata_records, files, ros_distro; start_time, end_time, start_iso,
    end_iso, duration, messages over every message read; for CSV rows, columns,
    column_names, layout, time_column, time_unit).
    A log that cannot be read at all (not a log format, nothing left of a damaged file, a CSV
    without position columns) raises BadLog; a bag without usable signals is described, with
    ``usable`` false and ``error`` saying why.
    """
    from tdofdi_cli.logs.container import describe_container
    from tdofdi_cli.logs.detect import sniff

    o = replace(options or ReadOptions(), **changes, want_velocity=False)
    fmt = sniff(path)
    container = describe_container(path, fmt) if path != "-" else describe_container(path, "csv")
    out: dict[str, Any] = {
        "log": path,
        "format": fmt,
        "size_bytes": _size(path),
        "topics": [],
        "joints": {
            "requested": list(joints) if joints else None,
            "used": None,
            "source": None,
            "found": [],
            "missing": [],
        },
        "usable": False,
        "error": None,
        "signals": None,
        "samples": None,
        "start_time": None,
        "duration": None,
        "sample_time": None,
        "sample_time_source": "given" if o.sample_time else "estimated",
        "jitter": None,
        "placement": None,
        "pairing": None,
        "logging": None,
        "steps": None,
        "defects": None,
        "damage": {
            "damaged": False,
            "error": None,
            "bytes_total": _size(path),
            "bytes_read": _size(path),
            "messages_read": None,
            "messages_lost": None,
        },
        "warnings": [],
        "end_time": None,
        "start_iso": None,
        "end_iso": None,
        "container": container,
    }
    tlog = None
    if fmt != "csv":
        tlog = _read_topics(path, fmt, None, {o.torque_topic} if o.torque_topic else None)
        out["damage"] = _damage_dict(tlog)
        for td in tlog.topics.values():
            row = td.describe()
            row["joint_names"] = (
                list(td.names) if td.kind in ("joint_state", "controller_state") else None
            )
            out["topics"].append(row)
        log_joints = _log_joints(tlog)
        _message_span(container, tlog)
    else:
        log_joints = _csv_joints(path)

    def attempt(js: tuple[str, ...]) -> JointLog:
        if tlog is None:
            from tdofdi_cli.logs.csvlog import read_csv_samples
            from tdofdi_cli.logs.defects import condition
            from tdofdi_cli.logs.plausible import screen

            raw, layout = read_csv_samples(path, js, o)
            out["format"] = layout
            return condition(screen(raw, path, js), path, layout, js, o.sample_time, False)
        return _topic_joint_log(tlog, path, fmt, js, o)

    log = None
    if joints:
        out["joints"]["found"] = [j for j in joints if j in log_joints] if log_joints else []
        out["joints"]["missing"] = [j for j in joints if j not in log_joints]
        try:
            log = attempt(tuple(joints))
            out["usable"] = True
            out["joints"]["source"] = "model"
        except BadLog as err:
            out["error"] = str(err)
    if log is None and log_joints and tuple(log_joints) != tuple(joints or ()):
        try:
            log = attempt(tuple(log_joints))
            out["joints"]["source"] = "log"
            if not joints:
                out["usable"] = True
        except BadLog as err:
            if out["error"] is None:
                out["error"] = str(err)
    if log is None:
        if out["error"] is None:
            out["error"] = f"{path}: no joint positions found" + (
                " (a CSV log needs pos.<joint> columns, an RTDE recording actual_q_<i>, other "
                "layouts --columns)"
                if tlog is None
                else " (no sensor_msgs/JointState topic)"
            )
        if out["damage"]["damaged"] and not any(t["messages"] for t in out["topics"]):
            raise BadLog(f"{path}: damaged and nothing usable remains ({out['damage']['error']})")
        # A CSV is described (exit 0, usable false) when its header is one tdofdi reads and no
        # option was forced on it; text in no known layout, or a --sample-time/--time-unit the
        # data contradicts, is an error.
        forced = o.sample_time is not None or o.time_unit != "auto"
        if tlog is None and (not log_joints or forced):
            raise BadLog(out["error"])
        return out
    out["joints"]["used"] = list(log.joints)
    out["signals"] = log.signals
    d = dict(log.defects)
    out["samples"] = {"rows": d.pop("rows", None), "kept": d.pop("samples", log.samples)}
    out["start_time"] = log.start_time
    out["duration"] = float(log.time[-1] - log.time[0]) if log.samples else 0.0
    out["sample_time"] = log.sample_time
    out["jitter"] = d.pop("jitter", None)
    out["placement"] = d.pop("placement", None)
    out["pairing"] = d.pop("pairing", None)
    out["logging"] = d.pop("logging", None)
    out["steps"] = d.pop("steps", None)
    d.pop("damage", None)
    out["defects"] = d
    out["warnings"] = list(log.warnings)
    out["end_time"] = log.start_time + out["duration"]
    out["start_iso"] = iso_or_none(log.start_time)
    out["end_iso"] = iso_or_none(out["end_time"])
    if tlog is None:
        _csv_container(container, path, out, log)
    return out


def _span(container: dict[str, Any], start: float | None, end: float | None) -> None:
    container["start_time"], container["end_time"] = start, end
    container["start_iso"], container["end_iso"] = iso_or_none(start), iso_or_none(end)
    container["duration"] = None if start is None or end is None else end - start


def _message_span(container: dict[str, Any], tlog: TopicLog) -> None:
    """Times and count of every message read (log time, ns since the epoch)."""
    firsts = [td.first_ns for td in tlog.topics.values() if td.first_ns is not None]
    lasts = [td.last_ns for td in tlog.topics.values() if td.last_ns is not None]
    container["messages"] = sum(td.count for td in tlog.topics.values())
    _span(container, min(firsts) / 1e9 if firsts else None, max(lasts) / 1e9 if lasts else None)


def _csv_container(
    container: dict[str, Any], path: str, out: dict[str, Any], log: JointLog
) -> None:
    """Rows, columns, layout and time unit of a CSV log."""
    from tdofdi_cli.logs.csvlog import csv_source, header_names

    names, _ = header_names(csv_source(path))
    signals = log.signals or {}
    container.update(
        rows=(out["samples"] or {}).get("rows"),
        columns=len(names),
        column_names=names,
        layout=out["format"],
        time_column=signals.get("time"),
        time_unit=(signals.get("time_unit") or "").split(" ", 1)[0] or None,
    )
    _span(container, out["start_time"], out["end_time"])


def _regular(path: str) -> bool:
    from tdofdi_cli.files import not_a_file

    return not_a_file(path) is None


def _size(path: str) -> int | None:
    from tdofdi_cli.logs.source import is_stream, stream_bytes

    if is_stream(path):
        return len(stream_bytes(path))
    if not os.path.exists(path):
        return None
    if os.path.isdir(path):  # a bag folder: its regular files (a dangling link counts none)
        sizes = (os.stat(e.path).st_size for e in os.scandir(path) if _regular(e.path))
        return sum(sizes)
    return os.path.getsize(path)


def _log_joints(tlog: TopicLog) -> tuple[str, ...]:
    """Names of the JointState topic with the most messages (the likely position topic)."""
    js = [td for td in tlog.topics.values() if td.kind == "joint_state" and td.names]
    if not js:
        return ()
    plain = [td for td in js if not _is_command_name(td.channel.topic)] or js
    best = max(plain, key=lambda td: (len(td.names), td.count))
    return tuple(best.names)


def _is_command_name(topic: str) -> bool:
    from tdofdi_cli.logs.topics import COMMAND_HINT

    return bool(COMMAND_HINT.search(topic))
