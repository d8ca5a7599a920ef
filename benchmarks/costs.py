"""What the momentum observer and calibration cost, each beside its yardstick in the same run.

    python benchmarks/costs.py [--repeat 7] [--samples 120000] [--logs 10]

- ``momentum``: ``tdofdi detect --observer momentum`` (its thresholds) beside ``--observer
  td`` on the same CSV log of ``--samples`` samples (a PUMA 560 at 1 kHz, out and back and
  at rest), each a whole command (imports, reading, detection). Target: ≤ 1.3.
- ``calibrate``: ``tdofdi calibrate`` on ``--logs`` logs beside ``tdofdi detect`` on the same
  logs with the thresholds it wrote (default friction fit, momentum observer). Target: ≤ 1.3.

The commands run in turn (A B A B ...), each in a fresh process; the figure is the median of
the pairs' ratios, with the medians of the times.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TDOFDI = [sys.executable, "-m", "tdofdi_cli", "-q"]


def _run(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run([*TDOFDI, *args], check=True, capture_output=True)
    return time.perf_counter() - t


def paired(a: list[str], b: list[str], repeat: int) -> tuple[float, float, float]:
    """Median time of ``a``, of ``b`` and median ratio a/b over ``repeat`` pairs."""
    _run(a), _run(b)  # warm the page cache
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(_run(a))
        tb.append(_run(b))
    ratio = statistics.median(x / y for x, y in zip(ta, tb))
    return statistics.median(ta), statistics.median(tb), ratio


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--samples", type=int, default=120_000)
    ap.add_argument("--logs", type=int, default=10)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        half = a.samples / 2000.0
        big = str(d / "big.csv")
        subprocess.run(
            [*TDOFDI, "simulate", "-o", big, "--duration", f"{half / 2:g}", "--hold",
             f"{half / 2:g}", "--back"],
            check=True,
        )  # fmt: skip
        th = {}
        for obs in ("td", "momentum"):
            th[obs] = str(d / f"{obs}.json")
            subprocess.run(
                [*TDOFDI, "calibrate", "--observer", obs, big, "-o", th[obs]], check=True
            )
        ta, tb, r = paired(
            ["detect", "--thresholds", th["momentum"], big],
            ["detect", "--thresholds", th["td"], big],
            a.repeat,
        )
        print(f"detect, {a.samples} samples: momentum {ta:.2f} s, td {tb:.2f} s: {r:.2f} x")
        logs = []
        for i in range(a.logs):
            logs.append(str(d / f"l{i}.csv"))
            subprocess.run(
                [*TDOFDI, "simulate", "-o", logs[-1], "--seed", str(i), "--back", "--duration",
                 "3", "--hold", "2"],
                check=True,
            )  # fmt: skip
        out = str(d / "th.json")
        subprocess.run([*TDOFDI, "calibrate", *logs, "-o", out], check=True)
        ta, tb, r = paired(
            ["calibrate", *logs, "-o", str(d / "again.json"), "--force"],
            ["detect", "--thresholds", out, *logs],
            a.repeat,
        )
        print(
            f"{a.logs} logs of 10 000 samples: calibrate {ta:.2f} s, detect {tb:.2f} s: {r:.2f} x"
        )


if __name__ == "__main__":
    main()
