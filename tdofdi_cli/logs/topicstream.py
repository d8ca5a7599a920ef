"""A long MCAP file or bag read for its time base first, then block by block.

:func:`read_log` with ``stream=True`` reads an MCAP file, a ROS 1 bag, a ROS 2 bag folder or
a ``.db3`` of :data:`STREAMED_BYTES` or more (on disk: not stdin) the way :mod:`.stream`
reads a long CSV file (:class:`TopicPlan`):

1. **Topics and times**: the file is scanned as for the whole log (:func:`topics.scan`:
   every topic counted, the readable ones decoded), but the values are not kept: per
   message only its log time and header stamp (16 bytes), and per topic whether some
   message has a finite value for every joint, which is all that
   :func:`topics.select_signals` asks of them. :func:`topics.plan_samples` then makes, from
   the times alone, every decision of the whole-log path: the clock, repeated stamps, the
   command each sample takes.
2. **Usable samples**: the position and the command topics are decoded again, in one
   pass over the file (:func:`topic_chunks`, :data:`CHUNK_MESSAGES` messages at a time),
   and the samples are assembled as the whole-log path assembles them
   (:class:`TopicRows`); each chunk is screened (:class:`plausible.Tally`) and only whether
   each sample is usable is kept, the samples' values going to a temporary file
   (:class:`.spill.Spill`). :func:`defects.condition` runs on the stand-ins of
   :func:`stream.stand_ins`, as for a CSV file.
3. **Values** (:class:`~.stream.StreamedLog`): read back from the spill, chunk after chunk,
   as the blocks ask for them; without room for a spill (source :class:`TopicRows`) the
   samples are decoded and assembled again.

Read whole instead (:class:`~.stream.Unstreamable`; the same report, memory that grows with
the log): position or command messages recorded out of order (sorting moves them across the
file), short runs of repeated positions (whether the arm moved needs the readings), a log
whose stamps fit no grid and that has logged velocities (they place the samples then), and
a file that gives other messages on the second reading. A log that is not usable at all
(no position topic, nothing left of a damaged file) fails in the first pass with the whole
log's error.

What stays per sample: the time and the grid index of each kept sample (16 bytes), as for
CSV, and the command each sample takes (8 bytes); the first pass holds both topics' times
(32 bytes a sample) while the plan is made. All of them are file-backed, as for CSV
(:func:`.spill.log_zeros`, :class:`.spill.Column`): the memory does not grow with the log.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.pieces import spans
from tdofdi_cli.logs.spill import Spill, log_zeros, spill_budget, tidy
from tdofdi_cli.logs.stream import (
    PROBE_ROWS,
    Chunk,
    RepeatRuns,
    StreamedLog,
    Unstreamable,
    stand_ins,
)
from tdofdi_cli.logs.stream import streamed_log as _streamed_log

if TYPE_CHECKING:
    from tdofdi_cli.logs.defects import RawSamples
    from tdofdi_cli.logs.plausible import Tally
    from tdofdi_cli.logs.topics import SamplePlan, TopicData
    from tdofdi_cli.logs.types import JointLog

# An MCAP file or bag of this size or more streams (on disk). tdofdi's writer makes about
# 145 bytes a sample of a 6-joint log (zstd chunks): 16 MiB are some 115,000 samples. The
# whole log costs less below about 400,000 samples (detect's peak RSS, measured: 162 MiB
# whole, 189 streamed at 150,000 samples; 291 and 228 at 600,000), but from here on the
# peak stays within 30 % of the streamed path's, whatever the length (benchmarks/
# end_to_end.py --only mcap-rss). Tests lower it (monkeypatch), as csvlog.CHUNKED_BYTES.
STREAMED_BYTES = 16 * 2**20
# Messages decoded between two hand-overs of rows (a pass's memory, besides the file's chunk).
CHUNK_MESSAGES = 65536


def open_source(path: str, fmt: str, damage: Any) -> Iterator[tuple[str, Any]]:
    """The channels and messages of a topic-based log file (``fmt``: mcap, bag, rosbag2,
    db3; :func:`topics.scan`'s items)."""
    from tdofdi_cli.logs.bags import open_bag1, open_db3, open_rosbag2
    from tdofdi_cli.logs.mcaplog import open_mcap
    from tdofdi_cli.logs.topics import batched

    opener = {"mcap": open_mcap, "bag": open_bag1, "rosbag2": open_rosbag2, "db3": open_db3}[fmt]
    items = opener(path, damage)
    if fmt == "bag":  # ROS 1 readers give single messages: decode them in batches too
        items = batched(items)
    return items


# What one topic's reading hands over: messages, positions, velocities, efforts.
Decoded = tuple[int, np.ndarray, "np.ndarray | None", "np.ndarray | None"]


def topic_chunks(
    path: str,
    fmt: str,
    wanted: dict[str, tuple[list[int], bool, bool]],
    effort_topics: set[str] | None,
) -> Iterator[tuple[str, Decoded]]:
    """The ``wanted`` topics' messages decoded again in one pass over the file, as
    :func:`topics.scan` decodes them, handed over per topic :data:`CHUNK_MESSAGES` at a time
    (in file order within each topic): (topic, (messages, positions, velocities, efforts)).
    ``wanted[topic]`` = (columns, velocities?, efforts?): the values in those columns (NaN
    where a message lacks one), velocities and efforts only if asked."""
    from tdofdi_cli.logs.topics import Damage, scan_steps

    by_topic: dict[str, TopicData] = {}
    damage = Damage()  # the first pass stated the damage; this one stops where it stopped

    def take(topic: str, td: TopicData) -> tuple[str, Decoded]:
        cols, velocity, effort = wanted[topic]
        m = len(td.times.take())
        q = td.pos.take(cols)
        v = td.vel.take(cols) if velocity else td.vel.take([])
        e = td.eff.take(cols) if effort else td.eff.take([])
        return topic, (m, q, v if velocity else None, e if effort else None)

    items = open_source(path, fmt, damage)
    for _ in scan_steps(items, set(wanted), effort_topics, damage, None, by_topic):
        for topic in wanted:
            td = by_topic.get(topic)
            if td is not None and td.times.rows() >= CHUNK_MESSAGES:
                yield take(topic, td)
    for topic in wanted:
        td = by_topic.get(topic)
        if td is not None and td.times.rows():
            yield take(topic, td)


class TopicRows:
    """The raw samples of a topic-based log (those :func:`defects.condition` is given, in its
    order; :class:`~.stream.RawRows`), read again from the file: the position topic's
    messages in file order less those that repeat a stamp, each with its command (the
    command topic read in the same pass, its messages held from the earliest a sample still
    needs) or the position topic's own effort. What is held beyond a chunk of each topic is
    what the file's order puts between a sample and its command (nothing, in a recording)."""

    def __init__(
        self,
        path: str,
        fmt: str,
        plan: SamplePlan,
        pos: TopicData,
        tq: TopicData,
        effort_topics: set[str] | None,
        velocity: bool,
    ) -> None:
        self.path, self.fmt = path, fmt
        # what the samples' assembly reads of the plan (not its times: the log has them)
        self.cols, self.command_cols, self.keep = plan.cols, plan.command_cols, plan.keep
        self.command = None
        if plan.command is not None:
            self.command = plan.command
        self.pos_topic, self.tq_topic = pos.channel.topic, tq.channel.topic
        self.same = tq is pos
        self.messages = pos.decoded
        self.effort_topics = effort_topics
        self.velocity = velocity
        self.any_velocity = False  # whether a position message read had a finite velocity

    def chunks(self) -> Iterator[Chunk]:
        wanted = {self.pos_topic: (self.cols, self.velocity, self.same)}
        if not self.same:
            wanted[self.tq_topic] = (self.command_cols, False, True)
        source = topic_chunks(self.path, self.fmt, wanted, self.effort_topics)
        positions: deque[Decoded] = deque()
        commands = _Commands(len(self.cols))

        def pull() -> bool:
            """The next hand-over of the reading, to its topic's queue; False at the end."""
            got = next(source, None)
            if got is None:
                return False
            topic, item = got
            if topic == self.pos_topic:
                positions.append(item)
            else:
                assert item[3] is not None
                commands.add(item[3])
            return True

        msg0 = raw0 = 0
        while positions or pull():
            if not positions:
                continue
            m, q, v, e = positions.popleft()
            if v is not None and not self.any_velocity:  # (build_samples: before the repeats go)
                self.any_velocity = bool(np.isfinite(v).any())
            if self.keep is not None:
                keep = self.keep[msg0 : msg0 + m]
                q = q[keep]
                v = None if v is None else v[keep]
                e = None if e is None else e[keep]
            msg0 += m
            k = len(q)
            if self.same:
                assert e is not None
                u = e
            else:
                assert self.command is not None
                idx = self.command[raw0 : raw0 + k]
                while commands.end <= int(idx.max(initial=-1)):
                    if not pull():
                        raise BadLog(f"{self.path}: the file changed while it was read")
                u = commands.take(idx)
            yield raw0, q, u, v
            raw0 += k
        if msg0 != self.messages:
            raise BadLog(f"{self.path}: the file changed while it was read")


class _Commands:
    """The command topic's rows as the reading hands them over: each sample's command from
    the rows held (those from the earliest command a sample still needs)."""

    def __init__(self, width: int) -> None:
        self.base = 0  # command row of held[0]
        self.held = np.empty((0, width))

    @property
    def end(self) -> int:
        """The command row after the last held."""
        return self.base + len(self.held)

    def add(self, e: np.ndarray) -> None:
        self.held = np.concatenate([self.held, e]) if len(self.held) else e

    def take(self, idx: np.ndarray) -> np.ndarray:
        """Commands ``idx`` (-1: none, NaN; the others in order and held)."""
        has = idx >= 0
        u = np.full((len(idx), self.held.shape[1]), np.nan)
        if not has.any():
            return u
        at = idx[has]
        lo = int(at[0])  # in order (checked when the plan was made)
        if lo > self.base:  # no later sample needs the rows before lo
            self.held = self.held[lo - self.base :]
            self.base = lo
        u[has] = self.held[at - self.base]
        return u


def _in_order(command: np.ndarray) -> bool:
    """Whether the samples' commands (-1: none) never go back, piece by piece."""
    last = -1
    for s in spans(len(command)):
        c = command[s]
        c = c[c >= 0]
        if c.size:
            if c[0] < last or bool(np.any(c[1:] < c[:-1])):
                return False
            last = int(c[-1])
    return True


class TopicPlan:
    """The streamed reading of one topic-based log (see the module docstring): given the
    position and command topics picked from the first pass, :meth:`samples` gives the raw
    samples with stand-ins for the values, :meth:`log` the streamed log from them."""

    def __init__(
        self,
        path: str,
        fmt: str,
        joints: tuple[str, ...],
        sample_time: float | None,
        want_velocity: bool,
        time_source: str,
        torque_pairing: str,
        effort_topics: set[str] | None,
    ) -> None:
        self.path, self.fmt, self.joints = path, fmt, joints
        self.sample_time, self.want_velocity = sample_time, want_velocity
        self.time_source, self.torque_pairing = time_source, torque_pairing
        self.effort_topics = effort_topics
        self.tally: Tally | None = None
        self.has_vel = False
        self.rows = 0
        self.source: TopicRows | Spill | None = None
        self.probe: np.ndarray | None = None  # the first raw rows' positions (samples)

    def samples(self, pos: TopicData, tq: TopicData) -> RawSamples:
        """The raw samples, with :func:`~.stream.stand_ins` for the values (steps 1 and 2)."""
        from tdofdi_cli.logs.plausible import Tally
        from tdofdi_cli.logs.topics import plan_samples, trim_heap, with_values

        plan = plan_samples(
            pos, tq, self.joints, self.time_source, self.torque_pairing, self.want_velocity, True
        )
        trim_heap()  # the first pass's blocks and the pairing's temporaries: given back
        if plan.order is not None or plan.command_order is not None:
            raise Unstreamable("messages out of order")
        if plan.command is not None and not _in_order(plan.command):
            raise Unstreamable("commands paired out of order")
        n, N = len(self.joints), plan.samples
        rows = TopicRows(self.path, self.fmt, plan, pos, tq, self.effort_topics, plan.velocity)
        # Velocities screened and used only when some are finite (build_samples): both
        # screens are kept until the pass has seen them all.
        tally, tally_v = Tally(), Tally() if plan.velocity else None
        with_v = self.want_velocity and plan.velocity
        runs, runs_v = RepeatRuns(n), RepeatRuns(n) if with_v else None
        usable = log_zeros(N, bool)
        usable_v = log_zeros(N, bool) if with_v else None
        t = plan.raw.time
        got = 0
        spill = Spill(spill_budget())  # the values, for the block pass (decoded twice, not 3x)
        probe: list[np.ndarray] = []  # the first rows' positions (defects.condition's probe)
        probed = 0
        try:
            for r0, q, u, v in rows.chunks():
                spill.add(q, u, v)  # as read, before the screen marks them
                if probed < PROBE_ROWS:
                    probe.append(np.array(q[: PROBE_ROWS - probed]))
                    probed += len(probe[-1])
                tt = t[r0 : r0 + len(q)]
                if tally_v is not None:
                    assert v is not None
                    tally_v.chunk(tt, {"position": q.copy(), "torque": u.copy(), "velocity": v})
                tally.chunk(tt, {"position": q, "torque": u})
                ok = np.isfinite(q).all(axis=1) & np.isfinite(u).all(axis=1)
                usable[r0 : r0 + len(q)] = ok
                runs.chunk(q[ok], u[ok], bool(plan.velocity))  # positions alone: the wider rule
                if runs_v is not None and usable_v is not None:
                    assert v is not None
                    ok_v = ok & np.isfinite(v).all(axis=1)
                    usable_v[r0 : r0 + len(q)] = ok_v
                    runs_v.chunk(q[ok_v], u[ok_v], True)
                got = r0 + len(q)
                tidy()  # the pages of the plan's file-backed arrays this chunk read
            trim_heap()
            if got != N:
                raise Unstreamable("the file gave other messages on its second reading")
            self.has_vel = plan.velocity and rows.any_velocity
            if self.has_vel and with_v:
                assert runs_v is not None and usable_v is not None
                runs, usable = runs_v, usable_v
            runs.finish()
            runs.check(t, usable, self.sample_time, bool(plan.velocity and rows.any_velocity))
            self.tally = tally_v if self.has_vel else tally
            self.rows = N
            self.probe = np.vstack(probe) if probe else None
            rows.velocity = self.want_velocity and self.has_vel  # what the blocks read
        except BaseException:  # a log that cannot stream: its spill file closed now
            spill.close()
            raise
        self.source = spill if spill.complete else rows
        zeros = np.broadcast_to(np.zeros(1), (N, 1))
        raw = with_values(plan, pos, stand_ins(usable, t), zeros, None)
        if self.has_vel:
            raw.signals["velocity"] = f"{pos.channel.topic} velocity"
        return raw

    def log(self, raw: RawSamples) -> StreamedLog:
        """The streamed log of :meth:`samples`' raw samples (their warnings completed)."""
        from tdofdi_cli.logs.defects import NeedsValues, condition
        from tdofdi_cli.logs.topics import trim_heap

        assert self.tally is not None and self.source is not None
        self.tally.finish(raw, self.path, self.joints)
        try:
            plan: JointLog = condition(
                raw,
                self.path,
                self.fmt,
                self.joints,
                self.sample_time,
                False,
                True,
                consume=True,
                probe=self.probe,
            )
        except NeedsValues as err:
            raise Unstreamable(
                "its time base needs its values (timestamps on no fixed-rate grid)"
            ) from err
        trim_heap()
        return _streamed_log(plan, self.rows, self.source, self.want_velocity and self.has_vel)
