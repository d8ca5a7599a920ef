"""A host-side recorder: what a PC that logs a robot's state writes, as a transform of any log.

A robot controller samples its joints every controller period. A program on a PC polls (or
subscribes to) that state and writes rows stamped with the host's clock when it received
them. What it writes differs from the controller's samples in the ways real recordings show,
the class of logs tdofdi is developed against (:class:`Recorder`, :meth:`Recorder.draw`):

- **rate**: the logger's own, 50-500 Hz, not a divisor of the controller's. Each poll takes
  the latest controller sample, so the steps are an irregular number of controller periods
  (10 or 11 at 94 Hz from a 1 kHz controller, 5 or 6 from 500 Hz), and a logger polling
  faster than the controller reads one state twice;
- **stamps**: the host's receive time, the poll instant plus a receive delay: a small
  Gaussian jitter (clipped at 0.45 logger periods either way) and, now and then, a late
  delivery (heavy-tailed: a Pareto delay of shape 1.5) after which the samples queued behind
  it arrive at once, in order, early for their period;
- **repeated reads** (a row written twice, the copy received before the next row),
  **dropped samples** and **gaps** (the logger
  stalled for 0.05-0.5 s);
- rows written in **chunks whose order is shuffled** (time goes back in the file);
- positions **rounded** to a few decimals, torques too, stamps at µs or ms resolution, and
  a host clock that runs a few ppm fast or slow.

:func:`record` applies a recorder to a log's samples: the simulator's run (``tdofdi simulate
--recorder``), or a recorded log (``benchmarks/recorder.py``). The rows' true instants stay
known (:attr:`Recorded.instant`), so a fault's onset maps onto the written log's time.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadOptions

if TYPE_CHECKING:
    from tdofdi_cli.logs.types import JointLog
    from tdofdi_cli.simulate.run import SimResult

# Gaussian receive jitter is clipped at this many logger periods either way.
JITTER_CLIP = 0.45
# Shape of the late deliveries' Pareto delay (a heavy tail with a finite mean).
LATE_SHAPE = 1.5
# A queue of samples behind a late one is received this far apart, s.
QUEUE_SPACING = 20e-6
# Host clock of the first row, s since the epoch (2023-11-14T22:13:20Z).
EPOCH = 1.7e9


@dataclass(frozen=True)
class Recorder:
    """How a host logger writes a robot's samples (module docstring).

    ``rate``: polls per second (Hz); 0 logs every source sample (no decimation: a 1 kHz log
    with host stamps). ``latency``: the receive delay's mean, s. ``jitter``: the standard
    deviation of its Gaussian part, in logger periods. ``late``: the probability per row of a
    late delivery, ``late_periods`` the scale of its Pareto delay in logger periods.
    ``repeats``: the probability that a row is written twice; ``drops`` that a row is lost;
    ``gaps_per_minute`` stalls of ``gap_seconds`` (a range) each. ``chunk``: rows written
    at a time; ``shuffle``: the probability that a chunk is written after the next one.
    ``decimals``, ``torque_decimals``: rounding of positions and torques (negative: none).
    ``stamp_resolution``: s (0: none). ``drift_ppm``: the host clock's rate error.
    """

    rate: float = 100.0
    latency: float = 0.002
    jitter: float = 0.05
    late: float = 0.0
    late_periods: float = 3.0
    repeats: float = 0.0
    drops: float = 0.0
    gaps_per_minute: float = 0.0
    gap_seconds: tuple[float, float] = (0.05, 0.5)
    chunk: int = 50
    shuffle: float = 0.0
    decimals: int = 4
    torque_decimals: int = 3
    stamp_resolution: float = 1e-6
    drift_ppm: float = 0.0

    def __post_init__(self) -> None:
        checks = {
            "rate": self.rate >= 0,
            "latency": self.latency >= 0,
            "jitter": self.jitter >= 0,
            "late": 0 <= self.late <= 1,
            "late_periods": self.late_periods > 0,
            "repeats": 0 <= self.repeats <= 1,
            "drops": 0 <= self.drops < 1,
            "gaps_per_minute": self.gaps_per_minute >= 0,
            "gap_seconds": 0 < self.gap_seconds[0] <= self.gap_seconds[1],
            "chunk": self.chunk >= 1,
            "shuffle": 0 <= self.shuffle <= 1,
            "stamp_resolution": self.stamp_resolution >= 0,
            "drift_ppm": abs(self.drift_ppm) < 1e5,
        }
        bad = [k for k, ok in checks.items() if not ok]
        numbers = [getattr(self, f.name) for f in fields(self)]
        finite = all(math.isfinite(float(x)) for v in numbers for x in np.atleast_1d(v))
        if bad or not finite:
            raise BadOptions(f"recorder: bad {', '.join(bad) or 'number'} ({self.spec})")

    @property
    def spec(self) -> str:
        """The recorder as a ``--recorder`` specification."""
        parts = []
        for f in fields(self):
            v = getattr(self, f.name)
            text = "/".join(f"{x:g}" for x in v) if isinstance(v, tuple) else f"{v:g}"
            parts.append(f"{f.name}={text}")
        return ",".join(parts)

    @classmethod
    def draw(cls, rng: np.random.Generator, **fixed: Any) -> Recorder:
        """A recorder drawn at random from the whole class (module docstring); ``fixed``
        keeps some fields."""
        drawn: dict[str, Any] = dict(
            rate=float(np.exp(rng.uniform(np.log(50.0), np.log(500.0)))),
            latency=float(rng.uniform(0.0, 0.005)),
            jitter=float(rng.choice([rng.uniform(0.0, 0.05), rng.uniform(0.05, 0.3)])),
            late=float(rng.choice([0.0, rng.uniform(0.0, 0.005)])),
            late_periods=float(rng.uniform(1.0, 5.0)),
            repeats=float(rng.uniform(0.0, 0.03)),
            drops=float(rng.choice([0.0, rng.uniform(0.0, 0.01)])),
            gaps_per_minute=float(rng.choice([0.0, rng.uniform(0.0, 2.0)])),
            chunk=int(rng.integers(5, 200)),
            shuffle=float(rng.choice([0.0, rng.uniform(0.0, 0.3)])),
            decimals=int(rng.choice([4, 4, 4, 5, 6])),
            torque_decimals=int(rng.choice([2, 3, 4])),
            stamp_resolution=float(rng.choice([1e-6, 1e-6, 1e-4, 1e-3])),
            drift_ppm=float(rng.uniform(-100.0, 100.0)),
        )
        drawn.update(fixed)
        return cls(**drawn)

    @classmethod
    def parse(cls, spec: str, rng: np.random.Generator | None = None) -> Recorder:
        """A ``--recorder`` specification: ``KEY=VALUE,...`` of the fields; a first word
        ``random`` draws the others from the class (:meth:`draw`, with ``rng``); ``host``
        starts from the defaults."""
        words = [w.strip() for w in spec.split(",") if w.strip()]
        base = "host"
        if words and "=" not in words[0]:
            base = words.pop(0)
        if base not in ("host", "random"):
            raise BadOptions(f"recorder {spec!r}: start with host or random, or KEY=VALUE")
        names = {f.name: f for f in fields(cls)}
        given: dict[str, Any] = {}
        for w in words:
            key, _, value = w.partition("=")
            key = key.strip()
            if key not in names:
                raise BadOptions(f"recorder: no setting {key!r}; settings: {', '.join(names)}")
            try:
                if key == "gap_seconds":
                    lo, _, hi = value.partition("/")
                    given[key] = (float(lo), float(hi or lo))
                elif key in ("chunk", "decimals", "torque_decimals"):
                    given[key] = int(value)
                else:
                    given[key] = float(value)
            except ValueError:
                raise BadOptions(f"recorder: {key}={value!r} is not a number") from None
        if base == "random":
            return cls.draw(rng if rng is not None else np.random.default_rng(0), **given)
        return replace(cls(), **given)


@dataclass(frozen=True)
class HostClock:
    """The host's clock: source time ``origin`` reads :data:`EPOCH`; it runs ``drift_ppm``
    fast (negative: slow)."""

    origin: float
    drift_ppm: float

    def __call__(self, t: Any) -> Any:
        return EPOCH + (np.asarray(t, dtype=float) - self.origin) * (1.0 + self.drift_ppm * 1e-6)


@dataclass
class Recorded:
    """The rows a recorder wrote, in file order. ``stamps``: host time, s since the epoch;
    ``instant``: each row's true sample instant on the source's time (s); ``position``,
    ``torque``, ``velocity``: the values written (rounded); ``delay``: the median of receive
    time minus instant, s; ``clock``: the host's clock; ``recorder``: its specification."""

    stamps: np.ndarray
    instant: np.ndarray
    position: np.ndarray
    torque: np.ndarray
    velocity: np.ndarray | None
    delay: float
    clock: HostClock
    recorder: str = ""

    def log_offset(self, t: float) -> float:
        """Source time ``t`` (s) as seconds after the written log's first sample: where an
        event at ``t`` appears in the log (received with the median delay)."""
        return float(self.clock(t + self.delay) - self.stamps.min())


def _polls(
    time: np.ndarray, rec: Recorder, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(source row of each poll, poll instant on the source's time)."""
    if rec.rate == 0:
        return np.arange(len(time)), np.asarray(time, dtype=float)
    period = 1.0 / rec.rate
    t0 = float(time[0]) + float(rng.uniform(0.0, period))
    polls = np.arange(t0, float(time[-1]), period)
    rows = np.searchsorted(time, polls, side="right") - 1
    return rows, polls


def record(
    time: np.ndarray,
    position: np.ndarray,
    torque: np.ndarray,
    velocity: np.ndarray | None,
    rec: Recorder,
    rng: np.random.Generator,
) -> Recorded:
    """The rows ``rec`` writes of a log whose samples are at ``time`` (s, increasing)."""
    time = np.asarray(time, dtype=float)
    rows, polls = _polls(time, rec, rng)
    if len(rows) < 4:
        raise BadOptions(f"recorder at {rec.rate:g} Hz leaves under 4 rows of this log")
    period = 1.0 / rec.rate if rec.rate > 0 else float(np.median(np.diff(time)))
    n = len(rows)
    # Receive delay: latency, clipped Gaussian jitter, late deliveries; a sample is never
    # received before the one sent before it (a queue), so a late one bunches those after.
    jitter = np.clip(rng.normal(0.0, rec.jitter, n), -JITTER_CLIP, JITTER_CLIP) * period
    late = rng.random(n) < rec.late
    extra = np.where(late, (rng.pareto(LATE_SHAPE, n) + 1.0) * rec.late_periods * period, 0.0)
    arrival = polls + rec.latency + jitter + extra
    # A FIFO queue that empties QUEUE_SPACING a sample: each row is received at its own
    # arrival or QUEUE_SPACING after the row before, whichever is later, a(k) = max over j <= k
    # of arrival(j) + (k - j) QUEUE_SPACING (rows behind a late one keep their order).
    step = np.arange(n) * QUEUE_SPACING
    arrival = np.maximum.accumulate(arrival - step) + step
    # Repeated reads: a row written twice, the copy stamped on its own receive.
    again = np.flatnonzero(rng.random(n) < rec.repeats)
    order = np.sort(np.concatenate([np.arange(n), again]), kind="stable")
    stamp = arrival[order]
    dup = np.flatnonzero(np.r_[False, order[1:] == order[:-1]])
    # (received between the original and the next row, so still in sequence)
    following = np.r_[arrival[1:], arrival[-1] + period][order[dup]]
    stamp[dup] += rng.uniform(0.0, 1.0, len(dup)) * (following - stamp[dup])
    src = rows[order]
    keep = rng.random(len(order)) >= rec.drops
    # Gaps: the logger stalled.
    span = float(polls[-1] - polls[0])
    for _ in range(int(rng.poisson(rec.gaps_per_minute * span / 60.0))):
        g0 = float(rng.uniform(polls[0], polls[-1]))
        length = float(rng.uniform(*rec.gap_seconds))
        keep &= ~((polls[order] >= g0) & (polls[order] < g0 + length))
    keep[0] = True
    stamp, src = stamp[keep], src[keep]
    instant = time[src]
    delay = float(np.median(stamp - instant))
    host = HostClock(float(time[0]), rec.drift_ppm)
    stamp = host(stamp)
    if rec.stamp_resolution > 0:
        stamp = np.round(stamp / rec.stamp_resolution) * rec.stamp_resolution
    # Written in chunks, some after the next one.
    idx = np.arange(len(stamp))
    chunks = [idx[a : a + rec.chunk] for a in range(0, len(idx), rec.chunk)]
    i = 0
    while i + 1 < len(chunks):
        if rng.random() < rec.shuffle:
            chunks[i], chunks[i + 1] = chunks[i + 1], chunks[i]
            i += 2
        else:
            i += 1
    written = np.concatenate(chunks)

    def rounded(x: np.ndarray, d: int) -> np.ndarray:
        return np.round(x, d) if d >= 0 else np.asarray(x, dtype=float)

    return Recorded(
        stamps=stamp[written],
        instant=instant[written],
        position=rounded(position[src][written], rec.decimals),
        torque=rounded(torque[src][written], rec.torque_decimals),
        velocity=None if velocity is None else rounded(velocity[src][written], 4),
        delay=delay,
        clock=host,
        recorder=rec.spec,
    )


def as_log(rec: Recorded, joints: tuple[str, ...], path: str = "<recorded>") -> JointLog:
    """The written rows as a :class:`JointLog` for the log writers (rows in the order written,
    time the host stamps after the earliest)."""
    from tdofdi_cli.logs.types import JointLog

    start = float(rec.stamps.min())
    N = len(rec.stamps)
    return JointLog(
        path=path,
        format="recorded",
        joints=tuple(joints),
        time=rec.stamps - start,
        start_time=start,
        position=rec.position,
        torque=rec.torque,
        sample_time=float(np.median(np.abs(np.diff(np.sort(rec.stamps))))) if N > 1 else 0.0,
        grid=np.arange(N),
        velocity=rec.velocity,
    )


def recorded_run(result: SimResult, spec: str, seed: int) -> tuple[JointLog, str]:
    """A simulated run as the recorder ``spec`` (:meth:`Recorder.parse`, random draws from
    ``seed``) writes it, and its truth (``--truth``) with every fault's onset and end in the
    written log's time (``source_onset_offset``: on the controller's)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7265636F]))
    rec = Recorder.parse(spec, rng)
    out = record(result.time, result.q_measured, result.torque_command, result.velocity, rec, rng)
    truth = result.truth()
    start = float(out.stamps.min())
    for f in truth["faults"]:
        f["source_onset_offset"] = f["onset_offset"]
        f["onset_offset"] = out.log_offset(f["onset_offset"])
        f["onset_time"] = start + f["onset_offset"]
        if f.get("end_offset") is not None:
            f["source_end_offset"] = f["end_offset"]
            f["end_offset"] = out.log_offset(f["end_offset"])
    truth["recorder"] = rec.spec
    truth["start_time"] = start
    truth["samples"] = len(out.stamps)
    return as_log(out, tuple(result.joints)), json.dumps(truth, indent=2) + "\n"
