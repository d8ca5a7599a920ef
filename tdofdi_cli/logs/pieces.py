"""Log-wide statistics of values derived from a log's arrays, piece by piece.

The time base (:mod:`.timebase`, :mod:`.defects`) decides from log-wide medians and
percentiles of derived values (steps between stamps, a grid fit's residuals). Computed as
``np.median(np.diff(t))`` each takes several log-sized temporaries; a long streamed log
(:mod:`.stream`) holds only its times, so here the derived values are made in pieces of
:data:`PIECE` rows (a :data:`Values` source: a function that makes them again on every call)
and the order statistics are found exactly by narrowing a value range over a few passes
(:func:`kth`). :func:`percentile` and :func:`median` are NumPy's (``method="linear"``), to
the bit: every log, held whole or streamed, is conditioned by these same functions.

A streamed log's own arrays of its length (stamps, grid, times) are mapped from temporary
files (:mod:`.spill`); every :data:`TIDY` pieces, :func:`spans` lets their pages go to the
page cache (:func:`.spill.tidy`), so that a pass over them, here or anywhere in pieces,
keeps a few pieces in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from tdofdi_cli.logs.spill import log_zeros, tidy

PIECE = 1 << 16
TIDY = 16  # pieces between two tidy-ups of the file-backed pages
# Candidates few enough to sort outright; bins per narrowing pass.
_FEW = 1 << 18
_BINS = 1024
_SAMPLE = 1 << 16  # values in the sample that brackets a rank

Values = Callable[[], Iterator[np.ndarray]]


def spans(n: int, size: int = PIECE, tidy_every: int = TIDY) -> Iterator[slice]:
    """Slices of ``size`` rows covering [0, n); the file-backed pages let go every
    ``tidy_every`` of them."""
    for i, a in enumerate(range(0, n, size)):
        if i and i % tidy_every == 0:
            tidy()
        yield slice(a, min(n, a + size))


def diffs(
    x: np.ndarray, finite: bool = False, positive: bool = False, scale: float = 1.0
) -> Values:
    """The source of ``np.diff(x) / scale`` (of ``x``'s finite values only when ``finite``;
    only the positive steps when ``positive``)."""

    def source() -> Iterator[np.ndarray]:
        last: np.ndarray | None = None
        for s in spans(len(x)):
            if finite:
                piece = x[s]
                piece = piece[np.isfinite(piece)]
                if piece.size == 0:
                    continue
                d = np.diff(piece if last is None else np.concatenate([last, piece]))
                last = piece[-1:]
            else:
                d = np.diff(x[max(0, s.start - 1) : s.stop])
            if scale != 1.0:
                d = d / scale
            if positive:
                d = d[d > 0]
            yield d

    return source


def breaks(x: np.ndarray, ok: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """The indices i (1 .. len(x) - 1) whose step x[i] - x[i - 1] is not ``ok`` (a test of
    an array of steps), piece by piece: where a grid's runs end."""
    parts = [np.zeros(0, dtype=np.int64)]
    for s in spans(len(x) - 1):
        d = np.diff(x[s.start : s.stop + 1])
        parts.append(np.flatnonzero(~ok(d)) + 1 + s.start)
    return np.concatenate(parts)


def repeats(x: np.ndarray) -> np.ndarray:
    """The indices i (1 .. len(x) - 1) where x[i] == x[i - 1], piece by piece."""
    parts = [np.zeros(0, dtype=np.int64)]
    for s in spans(len(x) - 1):
        parts.append(np.flatnonzero(x[s.start + 1 : s.stop + 1] == x[s]) + 1 + s.start)
    return np.concatenate(parts)


def without(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``x`` without the sorted ``rows``, copied piece by piece into :func:`log_zeros` (a
    broadcast stand-in column stays one)."""
    n = len(x) - len(rows)
    if x.ndim == 2 and x.strides[0] == 0:
        return np.broadcast_to(x[:1], (n, x.shape[1]))
    out = log_zeros((n, *x.shape[1:]), x.dtype)
    at = 0
    for s in spans(len(x)):
        a, b = np.searchsorted(rows, [s.start, s.stop])
        piece = np.delete(x[s], rows[a:b] - s.start, axis=0)
        out[at : at + len(piece)] = piece
        at += len(piece)
    return out


def count(source: Values) -> int:
    return sum(int(v.size) for v in source())


def extremes(source: Values) -> tuple[float, float]:
    """(min, max) of the values (NaN, NaN for none)."""
    lo, hi = np.inf, -np.inf
    seen = False
    for v in source():
        if v.size:
            seen = True
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    return (lo, hi) if seen else (np.nan, np.nan)


def kth(source: Values, k: int, n: int | None = None) -> float:
    """The k-th smallest value (0-based) of the values, which must not be NaN."""
    return ranks(source, [k], n)[0]


def ranks(source: Values, ks: list[int], n: int | None = None) -> list[float]:
    """The ks-th smallest values (0-based, ranks near each other) of the values (not NaN).

    A strided sample of the values brackets the ranks; one pass counts the values below and
    within the bracket, and a second sorts those within. Where the sample misleads (a
    bracket that misses, or holds too many different values), the range is narrowed by
    histograms, a pass each (:func:`_narrow`)."""
    n = count(source) if n is None else n
    lo_k, hi_k = min(ks), max(ks)
    if not (0 <= lo_k and hi_k < n):
        raise IndexError(f"ranks {ks} of {n} values")
    stride = max(1, n // _SAMPLE)
    # (copies: a strided view would keep its whole piece alive until the sample is made)
    sample = np.sort(np.concatenate([v[::stride].copy() for v in source()]))
    size = len(sample)
    spread = 4.0 * np.sqrt(size * 0.25) + 2 + (hi_k - lo_k) * size / n
    a = int(np.floor(lo_k / n * size - spread))
    b = int(np.ceil(lo_k / n * size + spread))
    lo = float(sample[a]) if a >= 0 else -np.inf
    hi = float(sample[b]) if b < size else np.inf
    del sample
    below, within, v_min, v_max = _tally(source, lo, hi, True)
    if below <= lo_k and hi_k < below + within:
        if v_min == v_max:
            return [v_min] * len(ks)
        if within <= _FEW:
            return _sorted_within(source, lo, hi, True, [k - below for k in ks])
        return [_narrow(source, k, lo, hi, True, below) for k in ks]
    return [_narrow(source, k, -np.inf, np.inf, True, 0) for k in ks]


def _tally(source: Values, lo: float, hi: float, closed: bool) -> tuple[int, int, float, float]:
    """(values under lo, values within, their min and max)."""
    below = within = 0
    v_min, v_max = np.inf, -np.inf
    for v in source():
        below += int(np.count_nonzero(v < lo))
        c = v[_within(v, lo, hi, closed)]
        if c.size:
            within += c.size
            v_min, v_max = min(v_min, float(c.min())), max(v_max, float(c.max()))
    return below, within, v_min, v_max


def _sorted_within(
    source: Values, lo: float, hi: float, closed: bool, ks: list[int]
) -> list[float]:
    c = np.concatenate([v[_within(v, lo, hi, closed)] for v in source()])
    c.partition(ks)
    return [float(c[k]) for k in ks]


def _narrow(source: Values, k: int, lo: float, hi: float, closed: bool, below: int) -> float:
    """The k-th smallest value, ``below`` values under ``lo`` and the k-th within the
    bracket: the bracket narrowed to one of :data:`_BINS` bins a pass, until few values or
    one value are left in it."""
    while True:
        _, n, v_min, v_max = _tally(source, lo, hi, closed)
        if v_min == v_max:
            return v_min
        if n <= _FEW:
            return _sorted_within(source, lo, hi, closed, [k - below])[0]
        edges = np.linspace(v_min, v_max, _BINS + 1)
        counts = np.zeros(_BINS, dtype=np.int64)
        for v in source():
            c = v[_within(v, lo, hi, closed)]
            b = np.clip(np.searchsorted(edges, c, side="right") - 1, 0, _BINS - 1)
            counts += np.bincount(b, minlength=_BINS)
        cum = np.cumsum(counts)
        b = int(np.searchsorted(cum, k - below, side="right"))
        below += int(cum[b - 1]) if b else 0
        lo, hi, closed = float(edges[b]), float(edges[b + 1]), b == _BINS - 1


def _within(v: np.ndarray, lo: float, hi: float, closed: bool) -> np.ndarray:
    return (v >= lo) & ((v <= hi) if closed else (v < hi))


def percentile(source: Values, q: float, n: int | None = None) -> float:
    """``np.percentile`` of the values (linear), of ``n`` values when known."""
    n = count(source) if n is None else n
    if n == 0:
        return float("nan")
    quantile = np.float64(q) / 100
    virtual = (n - 1) * quantile
    prev = float(np.floor(virtual))
    if virtual >= n - 1:
        return kth(source, n - 1, n)
    if virtual < 0:
        return kth(source, 0, n)
    a, b = ranks(source, [int(prev), int(prev) + 1], n)
    gamma = np.float64(virtual - prev)
    diff = np.float64(b) - np.float64(a)
    if gamma >= 0.5:
        return float(np.float64(b) - diff * (1 - gamma))
    return float(np.float64(a) + diff * gamma)


def median(source: Values, n: int | None = None) -> float:
    """``np.median`` of the values."""
    n = count(source) if n is None else n
    if n == 0:
        return float("nan")
    if n % 2:
        return kth(source, n // 2, n)
    a, b = ranks(source, [n // 2 - 1, n // 2], n)
    return float(np.mean(np.array([a, b])))


def pieces_of(x: np.ndarray) -> Values:
    """The source of an array's own values."""

    def source() -> Iterator[np.ndarray]:
        for s in spans(len(x)):
            yield x[s]

    return source
