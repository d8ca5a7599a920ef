"""Topic-based logs (MCAP, ROS 1 and ROS 2 bags): streaming, signal selection, pairing.

A *source* (:mod:`~tdofdi_cli.logs.mcaplog`, :mod:`~tdofdi_cli.logs.bags`) yields channel
announcements and raw messages in file order; :func:`scan` counts every topic and decodes,
into growing numpy blocks, only the topics of the types the observer reads (or the topics
named with ``--position-topic``/``--torque-topic``). No message object outlives its decode.

Signal selection (:func:`select_signals`), for the model's joints:

- positions: ``sensor_msgs/JointState`` topics whose ``name`` lists cover every joint, matched
  by name in every message. With several, the ones whose name says command/desired/reference/
  target/setpoint are set aside; exactly one must remain, else BadLog listing the candidates.
- commanded torque: ``std_msgs/Float64MultiArray`` with one value per joint (``data[i]`` is
  the i-th joint of ``--joints``, or of the model's joint order without it),
  ``control_msgs/JointTrajectoryControllerState`` (``output.effort`` by ``joint_names``), or
  the ``effort`` of a JointState topic other than the position topic whose name says
  command/desired/reference/target/setpoint. The measured ``effort`` of the position topic is
  used only when ``--torque-topic`` names the position topic, and then with a warning.

Time: the position samples are the clock. ``time_source="header"`` takes their header stamps
(log time where a message has none or all stamps are zero), ``"log"`` the recorder's log
time. Pairing (``torque_pairing``): ``next`` (default) gives sample k the first command at or
after it and before sample k+1 — the command computed from that sample, published just after
it, which acts over [t_k, t_k+1); ``previous`` gives it the last command at or before it and
after sample k-1. Commands and samples are compared on header stamps when both topics are
stamped and the time source is ``header``, on log times when the positions have no stamps
either (or the time source is ``log``). A command topic without header stamps
(std_msgs/Float64MultiArray, the usual ros2_control command) beside stamped positions is
paired on the positions' header clock: the offset between the position topic's log times
and its stamps (median; reported) maps the command log times onto the stamp clock, and
since the recorder receives a command before or after the JointState of its period at
random, each sample's interval is centred on the commands' typical lag after their sample
(circular mean over the period; reported): with ``next`` sample k takes the command
recorded within half a period of t_k + lag, with ``previous`` the one of sample k-1. This
assumes the command of sample k is recorded within half a period of that typical lag.
``inspect`` reports the rule, the clock and how many samples have exactly one command.
A sample whose interval holds no command has no torque and is treated as a gap (counted as
``missing_commands``). When over a tenth of the samples would lose their command that way
(a command topic at another rate), each sample takes the nearest command in the chosen
direction instead.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import DTypeLike

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.defects import RawSamples
from tdofdi_cli.logs.messages import KINDS, Batch, Decoder, normalise_type
from tdofdi_cli.logs.pieces import count, diffs, median, repeats, spans, without
from tdofdi_cli.logs.spill import Column, log_zeros
from tdofdi_cli.wallclock import plural

_BLOCK = 65536
_NONE = np.empty(0)
COMMAND_HINT = re.compile(r"command|cmd|desired|reference|target|setpoint|goal", re.I)


@dataclass
class Channel:
    """One channel/connection of a source."""

    topic: str
    msgtype: str
    encoding: str  # cdr | ros1 | json | other
    msgdef: str | None = None


@dataclass
class Damage:
    """What a damaged file lost: bytes read, the error, messages the index promised."""

    bytes_total: int = 0
    bytes_read: int = 0
    error: str | None = None
    expected_messages: int | None = None
    appended: int = 0  # bytes of other data after the file's proper end (nothing lost)

    @property
    def damaged(self) -> bool:
        return self.error is not None


_LIBC: Any = None


def trim_heap() -> None:
    """Give freed heap memory back to the system (glibc ``malloc_trim``).

    The blocks are a few MB each; once glibc's adaptive mmap threshold has grown past that,
    they live on the heap, and without a trim the memory they held stays resident while the
    next arrays are built: a 1-hour log would peak 0.6 GB higher."""
    global _LIBC
    if _LIBC is None:
        try:
            import ctypes

            _LIBC = ctypes.CDLL("libc.so.6")
            _LIBC.malloc_trim  # noqa: B018  (probe: not glibc -> AttributeError)
        except (OSError, AttributeError):
            _LIBC = False
    if _LIBC:
        _LIBC.malloc_trim(0)


class _Blocks:
    """Rows appended one at a time (into fixed blocks) or many at once; the width may grow
    (new joint names), older rows then read NaN (``fill``) in the new columns."""

    def __init__(
        self,
        width: int,
        dtype: DTypeLike = float,
        fill: float = np.nan,
        summary: _FullRows | None = None,
        paged: bool = False,
    ) -> None:
        self.width = width
        self.dtype = dtype
        self.fill = fill
        self.parts: list[np.ndarray] = []
        self.cur: np.ndarray | None = None
        self.r = 0
        # A long log's first pass (:mod:`.topicstream`): each full block is summarised, not
        # kept (and small blocks do); or (``paged``: its times) kept in a temporary file,
        # mapped when read (a fixed width)
        self.summary = summary
        self.block = _BLOCK if summary is None else 4096
        self.paged = Column(dtype, width) if paged else None

    def flush(self) -> None:
        if self.cur is not None and self.r:
            if self.paged is not None:
                self.paged.add(self.cur[: self.r])
            elif self.summary is None:
                self.parts.append(self.cur[: self.r])
            else:
                self.summary.see(self.cur[: self.r])
        self.cur = None
        self.r = 0

    def rows(self) -> int:
        """Rows held."""
        held = sum(p if isinstance(p, int) else len(p) for p in self.parts)
        return held + self.r + (self.paged.n if self.paged is not None else 0)

    def column(self, c: int) -> np.ndarray:
        """Column ``c`` of every row, as one array (:meth:`array`'s, without the others;
        of a log's length: :func:`.spill.log_zeros`, filled piece by piece)."""
        parts = self.all_parts()
        out = log_zeros(self.rows(), self.dtype)
        r = 0
        for p in parts:
            n = p if isinstance(p, int) else len(p)
            for s in spans(n):
                at = slice(r + s.start, r + s.stop)
                if isinstance(p, int) or c >= p.shape[1]:
                    out[at] = self.fill
                else:
                    out[at] = p[s, c]
            r += n
        return out

    def take(self, cols: list[int] | None = None) -> np.ndarray:
        """:meth:`array`, then the rows are dropped (later rows go on from here)."""
        out = self.array(cols)
        self.parts, self.cur, self.r = [], None, 0
        self._new_column()
        return out

    def next_row(self) -> np.ndarray:
        if self.cur is None or self.r == self.block:
            self.flush()
            self.cur = np.full((self.block, self.width), self.fill, dtype=self.dtype)
        row = self.cur[self.r]
        self.r += 1
        return row

    def skip_row(self) -> None:
        """One row without values: only counted while no row has had values."""
        if self.cur is not None:
            self.next_row()
        elif self.parts and isinstance(self.parts[-1], int):
            self.parts[-1] += 1
        else:
            self.parts.append(1)  # type: ignore[arg-type]

    def extend(self, values: np.ndarray, cols: np.ndarray) -> None:
        """Append ``len(values)`` rows; ``values[:, i]`` goes to column ``cols[i]``.

        Rows with no values (``cols`` empty) are only counted while no row has had values.
        Rows are copied into the fixed blocks (large allocations the allocator returns to the
        system when released, unlike many small per-chunk arrays)."""
        m = len(values)
        if len(cols) == 0 and self.cur is None:
            if self.parts and isinstance(self.parts[-1], int):
                self.parts[-1] += m
            else:
                self.parts.append(m)  # type: ignore[arg-type]
            return
        done = 0
        while done < m:
            if self.cur is None or self.r == self.block:
                self.flush()
                self.cur = np.full((self.block, self.width), self.fill, dtype=self.dtype)
            take = min(m - done, self.block - self.r)
            if len(cols):
                self.cur[self.r : self.r + take, cols] = values[done : done + take]
            self.r += take
            done += take

    def _new_column(self) -> None:
        """The paged rows given up, an empty file for the next."""
        if self.paged is not None:
            self.paged.close()
            self.paged = Column(self.dtype, self.width)

    def widen(self, width: int) -> None:
        if width > self.width:
            if self.cur is not None:
                pad = np.full((len(self.cur), width - self.width), self.fill, dtype=self.dtype)
                self.cur = np.concatenate([self.cur, pad], axis=1)
            self.width = width

    def all_parts(self) -> list:
        """Arrays of rows, and ints (that many rows of ``fill``)."""
        paged = [self.paged.array()] if self.paged is not None and self.paged.n else []
        return [*paged, *self.parts, *([self.cur[: self.r]] if self.cur is not None else [])]

    def release(self) -> None:
        """Drop the rows (after :meth:`array`), to keep the peak memory of long logs down."""
        self.parts, self.cur, self.r = [], None, 0
        self._new_column()
        trim_heap()

    def array(self, cols: list[int] | None = None) -> np.ndarray:
        parts = self.all_parts()
        rows = sum(p if isinstance(p, int) else len(p) for p in parts)
        w = self.width if cols is None else len(cols)
        out = np.full((rows, w), self.fill, dtype=self.dtype)
        r = 0
        for p in parts:
            if isinstance(p, int):
                r += p
                continue
            if cols is None:
                out[r : r + len(p), : p.shape[1]] = p
            else:
                for i, c in enumerate(cols):
                    if 0 <= c < p.shape[1]:
                        out[r : r + len(p), i] = p[:, c]
            r += len(p)
        return out


class _FullRows:
    """Whether some row has a finite value in each of ``names``' columns (``index``: the
    topic's column of each name): :meth:`TopicData.has_values` of a topic whose values are
    not kept."""

    def __init__(self, names: tuple[str, ...], index: dict[str, int]) -> None:
        self.names = names
        self.index = index
        self.full = False

    def see(self, rows: np.ndarray) -> None:
        if self.full:
            return
        cols = [self.index.get(nm, -1) for nm in self.names]
        if not cols or min(cols) < 0 or max(cols) >= rows.shape[1]:
            return
        self.full = bool(np.isfinite(rows[:, cols]).all(axis=1).any())


def _rows(arr: np.ndarray, offs: np.ndarray, length: int) -> np.ndarray:
    """(m, length) bytes ``arr[offs[i] : offs[i] + length]``: a strided view when the
    messages are evenly spaced (two topics of fixed layouts interleaved), else a copy."""
    m = len(offs)
    if m > 1:
        stride = int(offs[1] - offs[0])
        if stride > 0 and bool((np.diff(offs) == stride).all()):
            from numpy.lib.stride_tricks import as_strided

            start = int(offs[0])
            return as_strided(arr[start:], shape=(m, length), strides=(stride, 1), writeable=False)
    return arr[offs[:, None] + np.arange(length)]


class TopicData:
    """Count, times and (if decoded) the values of one topic.

    ``track``: the values are not kept, only the times and, for these joints, whether some
    message has all their positions (efforts) finite (:meth:`has_values`; a long log's first
    pass, :mod:`.topicstream`)."""

    def __init__(
        self,
        channel: Channel,
        decode: bool,
        keep_effort: bool = True,
        track: tuple[str, ...] | None = None,
    ):
        self.channel = channel
        self.msgtype = normalise_type(channel.msgtype)
        self.kind = KINDS.get(self.msgtype)
        self.count = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.decode = decode and self.kind is not None
        # The measured effort of a position topic is not kept unless it may be the command
        # (a long log's effort column would otherwise cost as much as its positions).
        self.keep_effort = keep_effort
        self.decoder = (
            Decoder(channel.msgtype, channel.encoding, channel.msgdef) if self.decode else None
        )
        self.decoded = 0
        self.errors = 0
        self.first_error: str | None = None
        self.names: list[str] = []
        self.index: dict[str, int] = {}
        self._maps: dict[tuple[str, ...], np.ndarray] = {}
        # log ns, header stamp ns (-1: none); a long log's in a temporary file
        self.times = _Blocks(2, dtype=np.int64, fill=-1, paged=track is not None)
        self.track = track
        summary = None
        if track is not None:  # an array's columns are data[0..n-1]: named by their number
            names = tuple(map(str, range(len(track)))) if self.kind == "array" else track
            summary = _FullRows(names, self.index)
        self.pos = _Blocks(0, summary=summary)
        self.vel = _Blocks(0, summary=None if summary is None else _FullRows((), self.index))
        self.eff = _Blocks(0, summary=None if summary is None else _FullRows(names, self.index))
        self.mismatched = 0  # messages whose arrays do not match their names

    def _map(self, names: tuple[str, ...]) -> np.ndarray:
        m = self._maps.get(names)
        if m is None:
            for nm in names:
                if nm not in self.index:
                    self.index[nm] = len(self.names)
                    self.names.append(nm)
            w = len(self.names)
            for b in (self.pos, self.vel, self.eff):
                b.widen(w)
            m = np.array([self.index[nm] for nm in names], dtype=np.intp)
            self._maps[names] = m
        return m

    def _seen(self, first: int, last: int, count: int) -> None:
        self.count += count
        if self.first_ns is None or first < self.first_ns:
            self.first_ns = first
        if self.last_ns is None or last > self.last_ns:
            self.last_ns = last

    def add(self, log_ns: int, data: bytes) -> None:
        """One message."""
        self._seen(log_ns, log_ns, 1)
        if self.decode:
            self._decode_one(log_ns, data)

    def add_batch(self, log_ns: np.ndarray, buf: bytes, offs: np.ndarray, lens: np.ndarray) -> None:
        """Messages ``buf[offs[i] : offs[i] + lens[i]]`` logged at ``log_ns[i]``.

        Messages of one fixed layout (same length, names and counts) are decoded together
        (:meth:`Decoder.decode_batch`); anything else one by one.
        """
        m = len(log_ns)
        if m == 0:
            return
        self._seen(int(log_ns.min()), int(log_ns.max()), m)
        if not self.decode:
            return
        arr = np.frombuffer(buf, dtype=np.uint8)
        if self.decoder.fast and (lens == lens[0]).all():  # type: ignore[union-attr]
            mat = _rows(arr, offs, int(lens[0]))
            b = self.decoder.decode_batch(mat)  # type: ignore[union-attr]
            if b is not None:
                self._store_batch(log_ns, b)
                return
        for i in range(m):
            o, n = int(offs[i]), int(lens[i])
            self._decode_one(int(log_ns[i]), arr[o : o + n].tobytes())

    def _store_batch(self, log_ns: np.ndarray, b: Batch) -> None:
        m = len(log_ns)
        names = b.names if b.names is not None else tuple(str(i) for i in range(b.effort.shape[1]))
        cols = self._map(names)
        times = np.empty((m, 2), dtype=np.int64)
        times[:, 0] = log_ns
        times[:, 1] = -1 if b.stamps is None else b.stamps
        self.times.extend(times, np.array([0, 1]))
        none = np.empty(0, dtype=np.intp)
        eff = b.effort if self.keep_effort else np.empty((m, 0))
        for blk, vals in ((self.pos, b.position), (self.vel, b.velocity), (self.eff, eff)):
            if vals.shape[1] == len(cols):
                blk.extend(vals, cols)
            else:
                if vals.shape[1]:
                    self.mismatched += m
                blk.extend(np.empty((m, 0)), none)
        self.decoded += m

    def _decode_one(self, log_ns: int, data: bytes) -> None:
        try:
            d = self.decoder.decode(data)  # type: ignore[union-attr]
        except ValueError as err:
            self.errors += 1
            if self.first_error is None:
                self.first_error = str(err)
            return
        if d.names is None:  # Float64MultiArray: columns by position
            names = tuple(str(i) for i in range(len(d.effort)))
        else:
            names = d.names
        m = self._map(names)
        trow = self.times.next_row()
        trow[0] = log_ns
        trow[1] = -1 if d.stamp is None else d.stamp
        n = len(m)
        eff = d.effort if self.keep_effort else _NONE
        for blk, vals in ((self.pos, d.position), (self.vel, d.velocity), (self.eff, eff)):
            if len(vals) == n and n:
                blk.next_row()[m] = vals
            else:
                if len(vals):
                    self.mismatched += 1
                blk.skip_row()
        self.decoded += 1

    # -- summaries ------------------------------------------------------------------------------
    @property
    def rate(self) -> float | None:
        if self.count < 2 or self.first_ns is None or self.last_ns is None:
            return None
        if self.last_ns == self.first_ns:
            return None
        return (self.count - 1) / ((self.last_ns - self.first_ns) * 1e-9)

    def covers(self, joints: tuple[str, ...]) -> bool:
        return all(j in self.index for j in joints)

    def has_values(self, blk: _Blocks, joints: tuple[str, ...]) -> bool:
        if not self.covers(joints) or self.decoded == 0:
            return False
        if blk.summary is not None:
            if joints != blk.summary.names:
                raise ValueError(f"values of {joints} were not tracked")
            blk.flush()
            return blk.summary.full
        cols = [self.index[j] for j in joints]
        for p in blk.all_parts():
            if isinstance(p, int):
                continue
            if p.shape[1] > max(cols) and np.isfinite(p[:, cols]).all(axis=1).any():
                return True
        return False

    def describe(self) -> dict[str, Any]:
        rate = self.rate
        return {
            "topic": self.channel.topic,
            "type": self.msgtype,
            "encoding": self.channel.encoding,
            "messages": self.count,
            "rate_hz": None if rate is None else round(rate, 3),
        }


def scan(
    channels_and_messages: Iterator[tuple[str, Any]],
    only_topics: set[str] | None = None,
    effort_topics: set[str] | None = None,
    damage: Damage | None = None,
    track: tuple[str, ...] | None = None,
) -> dict[str, TopicData]:
    """Consume a source's stream: ``("channel", (cid, Channel))``, ``("message", (cid,
    log_ns, data))`` and ``("batch", (cid, log_ns[], buffer, offsets[], lengths[]))`` items.

    Decodes the readable types, or only ``only_topics`` when given; counts every topic. The
    effort of JointState topics is kept for topics whose name says command/desired/... and
    for ``effort_topics`` (a topic named with ``--torque-topic``). ``track``: keep no values,
    only what selection needs of them for these joints (:class:`TopicData`)."""
    by_topic: dict[str, TopicData] = {}
    for _ in scan_steps(channels_and_messages, only_topics, effort_topics, damage, track, by_topic):
        pass
    return by_topic


def scan_steps(
    channels_and_messages: Iterator[tuple[str, Any]],
    only_topics: set[str] | None,
    effort_topics: set[str] | None,
    damage: Damage | None,
    track: tuple[str, ...] | None,
    by_topic: dict[str, TopicData],
) -> Iterator[None]:
    """:func:`scan` into ``by_topic``, pausing after every item (a reader of a long log
    takes the decoded rows as they come, :func:`topic_chunks`)."""
    by_cid: dict[Any, TopicData] = {}
    try:
        for what, item in channels_and_messages:
            if what == "channel":
                cid, ch = item
                td = by_topic.get(ch.topic)
                if td is None:
                    decode = only_topics is None or ch.topic in only_topics
                    keep = (
                        KINDS.get(normalise_type(ch.msgtype)) != "joint_state"
                        or bool(COMMAND_HINT.search(ch.topic))
                        or ch.topic in (effort_topics or ())
                    )
                    td = TopicData(ch, decode, keep_effort=keep, track=track)
                    by_topic[ch.topic] = td
                by_cid[cid] = td
            elif what == "batch":
                cid, log_ns, buf, offs, lens = item
                td = by_cid.get(cid)
                if td is not None:
                    td.add_batch(log_ns, buf, offs, lens)
            else:
                cid, log_ns, data = item
                td = by_cid.get(cid)
                if td is not None:
                    td.add(log_ns, data)
            yield
    except Exception as err:  # a reader tripped on bytes no check foresaw: keep what came
        if damage is None:
            raise
        damage.error = f"{damage.error}; " if damage.error else ""
        damage.error += f"reading stopped ({type(err).__name__}: {err})"


def make_batch(cid: Any, msgs: list[tuple[int, bytes]]) -> tuple[str, Any]:
    """A ``("batch", ...)`` item from ``(log_ns, data)`` pairs of one channel."""
    lens = np.fromiter((len(d) for _, d in msgs), dtype=np.int64, count=len(msgs))
    offs = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
    log_ns = np.fromiter((t for t, _ in msgs), dtype=np.int64, count=len(msgs))
    return "batch", (cid, log_ns, b"".join(bytes(d) for _, d in msgs), offs, lens)


def batched(items: Iterator[tuple[str, Any]], size: int = 4096) -> Iterator[tuple[str, Any]]:
    """Group a source's single messages into per-channel ``("batch", ...)`` items (the
    fixed-layout decode path); channel items pass through, ahead of their messages."""
    pending: dict[Any, list[tuple[int, bytes]]] = {}
    count = 0

    def flush() -> Iterator[tuple[str, Any]]:
        for cid, msgs in pending.items():
            yield make_batch(cid, msgs)
        pending.clear()

    try:
        for what, item in items:
            if what == "message":
                cid, log_ns, data = item
                pending.setdefault(cid, []).append((log_ns, data))
                count += 1
                if count >= size:
                    yield from flush()
                    count = 0
            else:
                yield what, item
    except Exception:  # the source broke off: hand on what it gave first
        yield from flush()
        raise
    yield from flush()


def _candidates_text(topics: dict[str, TopicData], which: list[TopicData] | None = None) -> str:
    rows = which if which is not None else list(topics.values())
    out = []
    for td in rows:
        rate = td.rate
        out.append(
            f"{td.channel.topic} ({td.msgtype}, {plural(td.count, 'message')}"
            + (f", {rate:.4g} Hz)" if rate else ")")
        )
    return "; ".join(out) if out else "none"


def select_signals(
    topics: dict[str, TopicData],
    joints: tuple[str, ...],
    position_topic: str | None,
    torque_topic: str | None,
    path: str,
) -> tuple[TopicData, TopicData, list[str], list[str]]:
    """The position and command topics (see the module docstring), warnings about the choice,
    and the unambiguous picks (not warnings: the log's signals, and -v)."""
    notes: list[str] = []  # warnings: what the user should know about the choice
    picks: list[str] = []  # unambiguous picks: not warnings (inspect's signals, -v)
    listing = _candidates_text(topics)
    if position_topic is not None:
        pos = topics.get(position_topic)
        if pos is None:
            raise BadLog(f"{path}: no topic {position_topic!r}; topics: {listing}")
        if pos.kind != "joint_state":
            raise BadLog(
                f"{path}: --position-topic {position_topic} is a {pos.msgtype}, not a JointState"
            )
        _need_joints(pos, joints, "positions", path)
    else:
        cands = [
            td
            for td in topics.values()
            if td.kind == "joint_state" and td.has_values(td.pos, joints)
        ]
        if len(cands) > 1:
            plain = [td for td in cands if not COMMAND_HINT.search(td.channel.topic)]
            if len(plain) == 1:
                cands = plain
        if len(cands) != 1:
            js = [td for td in topics.values() if td.kind == "joint_state"]
            what = "no JointState topic carries" if not cands else "several JointState topics carry"
            raise BadLog(
                f"{path}: {what} positions of every joint ({', '.join(joints)}); name one with "
                f"--position-topic. Candidates: {_candidates_text(topics, js or None)}"
            )
        pos = cands[0]
        picks.append(
            f"positions from {pos.channel.topic} ({pos.msgtype}), picked as the only candidate"
        )

    if torque_topic is not None:
        tq = topics.get(torque_topic)
        if tq is None:
            raise BadLog(f"{path}: no topic {torque_topic!r}; topics: {listing}")
        if tq.kind is None:
            raise BadLog(
                f"{path}: --torque-topic {torque_topic} is a {tq.msgtype}; expected "
                "std_msgs/Float64MultiArray, sensor_msgs/JointState or "
                "control_msgs/JointTrajectoryControllerState"
            )
        _need_command(tq, joints, path)
        if tq is pos:
            notes.append(
                f"commanded torque: the measured effort of the position topic {tq.channel.topic}, "
                "as asked with --torque-topic (residuals then see the measured, not the "
                "commanded, torque)"
            )
    else:
        cands = [td for td in topics.values() if td is not pos and _is_command(td, joints)]
        if len(cands) != 1:
            what = "no topic" if not cands else "several topics"
            others = [td for td in topics.values() if td.kind is not None]
            raise BadLog(
                f"{path}: {what} with a commanded torque for every joint; name one with "
                f"--torque-topic (the measured effort of {pos.channel.topic} is not used as the "
                f"command unless named). Candidates: {_candidates_text(topics, others or None)}"
            )
        tq = cands[0]
        picks.append(
            f"commanded torque from {tq.channel.topic} ({tq.msgtype}), picked as the only candidate"
        )
    return pos, tq, notes, picks


def _need_joints(td: TopicData, joints: tuple[str, ...], what: str, path: str) -> None:
    if td.decoded == 0:
        why = f" ({td.first_error})" if td.first_error else ""
        raise BadLog(f"{path}: no readable message on {td.channel.topic}{why}")
    missing = [j for j in joints if j not in td.index]
    if missing:
        raise BadLog(
            f"{path}: {td.channel.topic} has no {what} for joint(s) {', '.join(missing)} "
            f"(names: {', '.join(td.names[:12])})"
        )


def _is_command(td: TopicData, joints: tuple[str, ...]) -> bool:
    if td.kind == "array":
        return (
            td.decoded > 0
            and len(td.names) == len(joints)
            and td.has_values(td.eff, tuple(td.names))
        )
    if td.kind == "controller_state":
        return td.has_values(td.eff, joints)
    if td.kind == "joint_state":
        return bool(COMMAND_HINT.search(td.channel.topic)) and td.has_values(td.eff, joints)
    return False


def _need_command(td: TopicData, joints: tuple[str, ...], path: str) -> None:
    if td.decoded == 0:
        why = f" ({td.first_error})" if td.first_error else ""
        raise BadLog(f"{path}: no readable message on {td.channel.topic}{why}")
    if td.kind == "array":
        if len(td.names) != len(joints):
            raise BadLog(
                f"{path}: {td.channel.topic} carries {len(td.names)} values a message; the model "
                f"has {len(joints)} joints (data[i] is joint i of --joints)"
            )
    else:
        _need_joints(td, joints, "effort", path)


def _command_columns(td: TopicData, joints: tuple[str, ...]) -> list[int]:
    if td.kind == "array":
        return list(range(len(joints)))
    return [td.index[j] for j in joints]


def _clean_stamps(t_ns: np.ndarray) -> bool:
    from tdofdi_cli.logs.defects import clean_clock

    if len(t_ns) < 3:
        return False
    rel = _seconds(t_ns, _least(t_ns))
    steps = diffs(rel, positive=True)
    n = count(steps)
    if not n:
        return False
    return clean_clock(rel, median(steps, n))


def _seconds(t_ns: np.ndarray, t0: int) -> np.ndarray:
    """``(t_ns - t0) * 1e-9`` as floats (piece by piece: a long log's times)."""
    out = log_zeros(len(t_ns))
    for s in spans(len(t_ns)):
        out[s] = t_ns[s] - t0
        out[s] *= 1e-9
    return out


def _least(t_ns: np.ndarray) -> int:
    """The smallest of the times (0 for none), piece by piece."""
    return min((int(t_ns[s].min()) for s in spans(len(t_ns))), default=0)


def _sorted(t: np.ndarray) -> bool:
    """Whether the times never go back (piece by piece)."""
    return not any(bool(np.any(d < 0)) for d in diffs(t)())


_CHUNK = 65536  # rows of the elementwise steps below, done in pieces to bound temporaries


def _times(td: TopicData, time_source: str) -> tuple[np.ndarray, bool]:
    """Chosen times (ns) and whether they are header stamps."""
    stamp = td.times.column(1)
    parts = list(spans(len(stamp)))
    if (
        time_source == "header"
        and len(stamp)
        and all(bool((stamp[s] >= 0).all()) for s in parts)
        and any(bool((stamp[s] > 0).any()) for s in parts)
    ):
        return stamp, True
    del stamp
    return td.times.column(0), False


def pair_commands(tp: np.ndarray, tc: np.ndarray, pairing: str) -> tuple[np.ndarray, int, bool]:
    """Index into the (sorted) command times for every position time; -1 where none.

    Returns the indices, the number of samples without a command, and whether the lenient
    rule (nearest command in the pairing direction) was used.
    """
    n = len(tp)
    jj = log_zeros(n, np.int64)
    ok = log_zeros(n, bool)
    strict = log_zeros(n, bool)
    for a in range(0, n, _CHUNK):
        b = min(n, a + _CHUNK)
        if pairing == "next":
            j = np.searchsorted(tc, tp[a:b], side="left")
            ok[a:b] = j < len(tc)
            jj[a:b] = np.minimum(j, len(tc) - 1)
            nxt = tp[a + 1 : b + 1] if b < n else np.r_[tp[a + 1 : b], np.iinfo(np.int64).max]
            strict[a:b] = ok[a:b] & (tc[jj[a:b]] < nxt)
        else:
            j = np.searchsorted(tc, tp[a:b], side="right") - 1
            ok[a:b] = j >= 0
            jj[a:b] = np.maximum(j, 0)
            prv = tp[a - 1 : b - 1] if a > 0 else np.r_[np.iinfo(np.int64).min, tp[: b - 1]]
            strict[a:b] = ok[a:b] & (tc[jj[a:b]] > prv)

    def unpaired(x: np.ndarray) -> int:
        return sum(int(np.count_nonzero(~x[s])) for s in spans(n))

    lenient = False
    if n and unpaired(strict) > 0.1 * n:
        strict = ok
        lenient = True
    del ok
    for s in spans(n):
        jj[s][~strict[s]] = -1
    return jj, unpaired(strict), lenient


def _log_offset(log_ns: np.ndarray, tp_ns: np.ndarray) -> int:
    """The recorder's clock minus the stamps (median, ns); ``log_ns`` is overwritten."""
    for s in spans(len(log_ns)):
        np.subtract(log_ns[s], tp_ns[s], out=log_ns[s])

    def offsets() -> Iterator[np.ndarray]:
        for s in spans(len(log_ns)):
            yield log_ns[s]

    return int(median(offsets))


def _on_header_clock(
    tp_ns: np.ndarray, offset: int, tc_log: np.ndarray
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Unstamped commands beside stamped positions (see the module docstring): the command
    times on the stamp clock, the position times that start each sample's interval, and
    what was estimated (ms). ``offset``: :func:`_log_offset`; ``tc_log``, the commands' log
    times, is moved onto the stamp clock in place."""
    tc = tc_log
    for s in spans(len(tc)):
        tc[s] -= offset
    steps = diffs(tp_ns, positive=True)
    n = count(steps)
    T = median(steps, n) if n else 1.0
    z = 0j  # the mean of each command's phase in the period, exp(2πi d / T)
    for a in range(0, len(tc), _CHUNK):
        c = tc[a : a + _CHUNK]
        j = np.clip(np.searchsorted(tp_ns, c), 1, len(tp_ns) - 1)
        before, after = tp_ns[j - 1], tp_ns[j]
        near = np.where(c - before <= after - c, before, after)
        d = (c - near).astype(float)
        z += complex(np.exp(2j * np.pi * d / T).sum())
    z /= max(len(tc), 1)
    lag = float(np.angle(z) / (2 * np.pi) * T)  # typical command time after its sample
    start = log_zeros(len(tp_ns), np.int64)
    for s in spans(len(tp_ns)):
        np.add(tp_ns[s], int(round(lag - T / 2)), out=start[s])
    return (
        tc,
        start,
        {"log_time_offset_ms": round(offset * 1e-6, 6), "command_lag_ms": round(lag * 1e-6, 6)},
    )


def _commands_per_interval(tp: np.ndarray, tc: np.ndarray, pairing: str) -> tuple[int, int, int]:
    """Samples whose interval (as :func:`pair_commands` draws it) holds exactly one, no, and
    several commands."""
    if len(tp) == 0:
        return 0, 0, 0
    last = tp[-1] + (tp[-1] - tp[-2] if len(tp) > 1 else 1)
    first = tp[0] - (tp[1] - tp[0] if len(tp) > 1 else 1)
    n = len(tp)
    one = none_ = several = 0
    for a in range(0, n, _CHUNK):
        b = min(n, a + _CHUNK)
        if pairing == "next":  # [t_k, t_k+1)
            edges = tp[a : b + 1] if b < n else np.r_[tp[a:b], last]
            counts = np.diff(np.searchsorted(tc, edges, side="left"))
        else:  # (t_k-1, t_k]
            edges = tp[a - 1 : b] if a > 0 else np.r_[first, tp[:b]]
            counts = np.diff(np.searchsorted(tc, edges, side="right"))
        one += int((counts == 1).sum())
        none_ += int((counts == 0).sum())
        several += int((counts > 1).sum())
    return one, none_, several


@dataclass
class SamplePlan:
    """What :func:`build_samples` decides from the topics' times alone: which position
    messages become samples, in which order, and which command each sample takes.

    ``order``: the sort of the position messages by time (None when they are in order);
    ``keep``: of the sorted messages, those kept (not repeating a stamp; None: all); ``cols``: the
    position topic's column of each joint; ``command_order``, ``command``: the sort of the
    command messages (None in order) and each sample's command among the sorted ones (-1:
    none), None when the torque is the position topic's own effort; ``velocity``: whether
    the logged velocities are read (asked for, or a jittery clock: placement may need them).
    """

    cols: list[int]
    command_cols: list[int]
    order: np.ndarray | None
    keep: np.ndarray | None
    command_order: np.ndarray | None
    command: np.ndarray | None
    velocity: bool
    raw: RawSamples  # times, warnings, defects and signals; no values yet

    @property
    def samples(self) -> int:
        return len(self.raw.time)

    def positions(self, x: np.ndarray) -> np.ndarray:
        """Position-message rows (file order) -> sample rows."""
        x = x[self.order] if self.order is not None else x
        return x if self.keep is None else x[self.keep]

    def torques(self, eff: np.ndarray) -> np.ndarray:
        """The command topic's rows (file order, the plan's columns) -> each sample's command
        (NaN without one)."""
        assert self.command is not None
        if self.command_order is not None:
            eff = eff[self.command_order]
        has = self.command >= 0
        u = eff[np.where(has, self.command, 0)]
        u[~has] = np.nan
        return u


def plan_samples(
    pos: TopicData,
    tq: TopicData,
    joints: tuple[str, ...],
    time_source: str,
    torque_pairing: str,
    want_velocity: bool = True,
    consume: bool = False,
) -> SamplePlan:
    """:func:`build_samples`' decisions, from the topics' times (see :class:`SamplePlan`);
    with ``consume`` the topics' times are released once read."""
    if time_source not in ("header", "log"):
        raise BadLog(f"time source must be header or log, not {time_source!r}")
    if torque_pairing not in ("next", "previous"):
        raise BadLog(f"torque pairing must be next or previous, not {torque_pairing!r}")
    warnings: list[str] = []
    cols = [pos.index[j] for j in joints]
    tp_ns, p_header = _times(pos, time_source)
    velocity = want_velocity or not _clean_stamps(tp_ns)
    # the position messages' log times: only where the pairing reads them
    log_ns = pos.times.column(0) if p_header and tq is not pos else None
    if consume:
        pos.times.release()
    # Messages recorded out of order: sorted by their time before they are paired.
    back = sum(int(np.count_nonzero(d < 0)) for d in diffs(tp_ns)())
    order = None
    if back:
        order = np.argsort(tp_ns, kind="stable")
        tp_ns = tp_ns[order]
        log_ns = None if log_ns is None else log_ns[order]
    # A message repeating the stamp of the one before is the same sample published twice:
    # dropped before pairing, so that it does not take the command of the sample it repeats.
    rep = repeats(tp_ns)
    n_rep = len(rep)
    keep = None
    if n_rep:
        keep = log_zeros(len(tp_ns), bool)
        for s in spans(len(tp_ns)):
            keep[s] = True
        keep[rep] = False
        tp_ns = without(tp_ns, rep)
        log_ns = None if log_ns is None else without(log_ns, rep)
    del rep
    if time_source == "header" and not p_header:
        warnings.append(f"{pos.channel.topic} has no header stamps: its log times are used")
    command = command_order = None
    command_cols: list[int] = cols
    if tq is pos:
        pairing = "same message"
        missing = 0
    else:
        tc_ns, c_header = _times(tq, time_source)
        header_clock = p_header and not c_header and len(tp_ns) > 2
        if not (p_header and c_header) and c_header:  # paired on log times
            del tc_ns
            tc_ns = tq.times.column(0)
        if consume:
            tq.times.release()
        detail: dict[str, Any] = {}
        if p_header and c_header:
            tp_pair, basis = tp_ns, "header stamps"
        elif header_clock:
            assert log_ns is not None  # and tc_ns the commands' log times (no stamps)
            offset = _log_offset(log_ns, tp_ns)
            log_ns = None
            tc_ns, tp_pair, detail = _on_header_clock(tp_ns, offset, tc_ns)
            basis = "the position topic's header clock"
        else:
            # the positions' log times (their own stamps when they have none)
            tp_pair = tp_ns if log_ns is None else log_ns
            basis = "log times"
        del log_ns
        command_cols = _command_columns(tq, joints)
        if _sorted(tc_ns):
            tc_sorted = tc_ns
        else:
            command_order = np.argsort(tc_ns, kind="stable")
            tc_sorted = tc_ns[command_order]
        command, missing, lenient = pair_commands(tp_pair, tc_sorted, torque_pairing)
        one, none_, several = _commands_per_interval(tp_pair, tc_sorted, torque_pairing)
        pairing_detail = {
            "rule": torque_pairing,
            "clock": basis,
            **detail,
            "one_command": one,
            "no_command": none_,
            "several_commands": several,
        }
        pairing = f"{torque_pairing} command by {basis}"
        if lenient:
            rule = (
                "first command at or after"
                if torque_pairing == "next"
                else "last command at or before"
            )
            warnings.append(
                f"{tq.channel.topic}: {one} of {len(tp_pair)} position samples have exactly one "
                f"command in their interval ({none_} none, {several} several, compared on "
                f"{basis}): each sample takes the {rule} it"
            )
            pairing += " (nearest, not one per interval)"
        if missing:
            warnings.append(
                f"{missing} position samples have no command of their own on "
                f"{tq.channel.topic}: treated as gaps"
            )
    t0 = _least(tp_ns)
    t_rel = _seconds(tp_ns, t0)
    none = np.empty((len(t_rel), 0))
    raw = RawSamples(time=t_rel, t0=t0 * 1e-9, position=none, torque=none, warnings=warnings)
    raw.defects["missing_commands"] = missing
    raw.defects["repeated_stamps"] = n_rep
    raw.defects["out_of_order"] = back
    if tq is not pos:
        raw.defects["pairing"] = pairing_detail
    raw.signals = {
        "position": {"topic": pos.channel.topic, "type": pos.msgtype},
        "torque": {
            "topic": tq.channel.topic,
            "type": tq.msgtype,
            "field": "effort"
            if tq.kind == "joint_state"
            else ("output.effort" if tq.kind == "controller_state" else "data"),
        },
        "time": "header stamps" if p_header else "log times",
        "pairing": pairing,
        "velocity": None,  # set once the velocities are read
    }
    return SamplePlan(cols, command_cols, order, keep, command_order, command, velocity, raw)


def build_samples(
    pos: TopicData,
    tq: TopicData,
    joints: tuple[str, ...],
    time_source: str,
    torque_pairing: str,
    consume: bool = False,
    want_velocity: bool = True,
) -> RawSamples:
    """Position samples with their paired command, in the model's joint order.

    With ``consume`` the topics' rows are released as they are converted (a long log then
    does not hold two copies). Logged velocities are kept when ``want_velocity`` or when the
    clock is jittery (the grid placement needs them then)."""
    plan = plan_samples(pos, tq, joints, time_source, torque_pairing, want_velocity, consume)
    q = plan.positions(pos.pos.array(plan.cols))
    if consume:
        pos.pos.release()
    v = None
    if plan.velocity:
        v = pos.vel.array(plan.cols)
        v = plan.positions(v) if np.isfinite(v).any() else None
    if consume:
        pos.vel.release()
    if tq is pos:
        u = plan.positions(pos.eff.array(plan.cols))
    else:
        eff = tq.eff.array(plan.command_cols)
        if consume:
            tq.eff.release()
        u = plan.torques(eff)
        del eff
    return with_values(plan, pos, q, u, v)


def with_values(
    plan: SamplePlan, pos: TopicData, q: np.ndarray, u: np.ndarray, v: np.ndarray | None
) -> RawSamples:
    """The plan's samples with these values (``v``: None without logged velocities)."""
    raw = plan.raw
    raw.position, raw.torque, raw.velocity = q, u, v
    raw.signals["velocity"] = f"{pos.channel.topic} velocity" if v is not None else None
    return raw


@dataclass
class TopicLog:
    """What a topic-based source gave: its topics and its damage."""

    topics: dict[str, TopicData]
    damage: Damage = field(default_factory=Damage)


def damage_warning(topics: dict[str, TopicData], damage: Damage) -> str | None:
    """A sentence on what a damaged file lost, or None."""
    if not damage.damaged:
        return None
    got = sum(td.count for td in topics.values())
    if damage.appended and damage.bytes_read + damage.appended == damage.bytes_total:
        return f"file damaged ({damage.error}, ignored): read all {got} messages, nothing lost"
    text = f"file damaged ({damage.error}): read {plural(got, 'message')}"
    lost = []
    if damage.bytes_read:
        text += f" from the first {damage.bytes_read} of {damage.bytes_total} bytes"
        lost.append(f"{damage.bytes_total - damage.bytes_read} bytes")
    if damage.expected_messages is not None and damage.expected_messages > got:
        lost.append(f"{plural(damage.expected_messages - got, 'message')} by the file's index")
    return text + (f"; the rest ({', '.join(lost)}) is lost" if lost else "; the rest is lost")
