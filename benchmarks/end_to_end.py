"""End-to-end figures, each beside its baseline from the same run.

Sections (``--only a,b``; all by default):

- ``csv``: ``tdofdi detect`` on a 600,000-sample 6-joint CSV log vs a bare
  ``python -c "import pandas; pandas.read_csv(LOG)"`` on the same file (target <= 4x, aim 2x).
- ``residuals``: ``tdofdi residuals LOG -o OUT`` vs pandas reading LOG and writing the frame it
  read (13 columns: the output's shape) with ``to_csv`` (target no slower, aim half).
- ``mcap``: ``tdofdi detect`` on a ROS 2 MCAP bag of the same log (``sensor_msgs/JointState`` +
  ``std_msgs/Float64MultiArray``, CDR) vs rosbags deserialising every message of it
  (target <= half).
- ``memory``: peak RSS of ``tdofdi detect`` on a 1-hour 1 kHz 7-joint CSV log (Panda arm;
  target < 2 GB), beside pandas.read_csv of the same file.
- ``scaling``: ``tdofdi detect`` on CSV logs of three sizes: time against samples.
- ``jobs``: ``tdofdi detect --jobs N`` over several logs, N = 1 and N = the cores.
- ``events``: ``tdofdi detect`` on the ``csv`` section's log with a recurring actuator fault
  (a 5 N m pulse of 0.2 s on joint 2 every 10 s: about 120 events) beside the same log
  healthy and ``pandas.read_csv``: what the events cost.
- ``rss``: peak RSS of ``tdofdi detect`` and of ``tdofdi residuals`` on 6-joint CSV logs of
  1x, 4x and 16x ``--rss-samples`` samples (target: within 30 % of each other, under 600 MB),
  each beside pandas.read_csv of the same file; the same for detect on the 4x and 16x logs
  with a recurring fault (a pulse every 5 s: about 240 and 960 events, whose windows are let
  go to the page cache as they are analysed), and with a fault that lasts the whole log (a
  30 N m torque error on joint 2: one event as long as the log). The files of 64 MB and more stream
  (``tdofdi_cli.blocks``, ``logs/stream.py``).
- ``mcap-rss``: peak RSS of ``tdofdi detect`` on 6-joint ROS 2 MCAP logs of 1x, 4x and 16x
  ``--rss-samples`` samples (tdofdi's writer: JointState + Float64MultiArray, zstd chunks),
  beside the same logs as CSV in the same run; with ``--baseline DIR`` (a source tree of
  another tdofdi, e.g. ``git archive main | tar -x -C DIR``) also that tdofdi's detect on
  the MCAP logs. MCAP files of ``logs.topicstream.STREAMED_BYTES`` and more stream
  (``logs/topicstream.py``).
- ``dask``: ``tdofdi detect --scheduler ADDRESS`` over the ``jobs`` section's logs on a local
  Dask cluster (``distributed.LocalCluster``, one thread per worker) of 1 and 2 workers,
  beside ``--jobs 1`` and ``--jobs 2`` (needs ``pip install tdofdi[dask]``).

Every command runs in a fresh process (imports included), best of ``--repeat``. Logs are
made in a temporary folder (benchmarks/_logs.py: smooth motion, model-consistent torques,
epoch timestamps) with tdofdi's own writers.

    python benchmarks/end_to_end.py [--only csv,residuals,mcap,memory,scaling,jobs,events,rss,
                                             mcap-rss,dask] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _logs import (  # noqa: E402
    ENV,
    TDOFDI,
    Workdir,
    bench_model,
    calibrate,
    peak_rss,
    prefault,
    synthetic_log,
    timed,
    with_torque_pulses,
    write,
)

SECTIONS = (
    "csv",
    "residuals",
    "mcap",
    "memory",
    "scaling",
    "jobs",
    "events",
    "rss",
    "mcap-rss",
    "dask",
)

# rosbags deserialising every message of an MCAP file (messages read with the mcap library);
# prints the messages and the seconds spent in deserialize_cdr alone.
ROSBAGS_DESERIALISE = """
import sys, time
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore
store = get_typestore(Stores.ROS2_HUMBLE)
with open(sys.argv[1], "rb") as fh:
    messages = [(s.name, m.data) for s, _, m in make_reader(fh).iter_messages()]
t0 = time.perf_counter()
for name, data in messages:
    store.deserialize_cdr(data, name)
print(len(messages), time.perf_counter() - t0)
"""

# Detection alone, in memory (the log read and its residuals computed first, untimed): best
# of 3 per log; prints seconds and events per log. Works with packages that have
# pipeline functions and with those that have pipeline.Analysis.
DETECT_STAGE = """
import sys, time
from tdofdi_cli.detect import detect
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import load_thresholds
th = load_thresholds(sys.argv[1])
try:
    from tdofdi_cli.pipeline import Analysis
    a = Analysis(Settings(), thresholds=th)
    model, config, read = a.model, a.config, a.read
    def residuals(log):
        return a.residuals(log, detection=True)
except ImportError:
    from tdofdi_cli.pipeline import log_residuals, open_log, with_thresholds_model
    s = with_thresholds_model(Settings(), th)
    model, config = s.load_model(), s.observer_config()
    def read(path):
        return open_log(path, s, model)
    def residuals(log):
        return log_residuals(log, s, model)
for path in sys.argv[2:]:
    log, best = read(path), float("inf")
    for _ in range(3):
        res = residuals(log)
        t0 = time.perf_counter()
        report = detect(log, res, th, model, config)
        best = min(best, time.perf_counter() - t0)
    print(best, len(report["faults"]) + len(report["alarms"]))
"""


def ratio_line(what: str, ours: float, base: float, target: str) -> None:
    print(f"  {what:52s} {ours / base:6.2f}   ({target})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--samples", type=int, default=600_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--hour-samples", type=int, default=3_600_000)
    ap.add_argument("--rss-samples", type=int, default=150_000)
    ap.add_argument(
        "--baseline", help="source tree of another tdofdi: mcap-rss runs its detect too"
    )
    args = ap.parse_args()
    only = [s for s in args.only.split(",") if s]
    for s in only:
        if s not in SECTIONS:
            ap.error(f"unknown section {s}; sections: {', '.join(SECTIONS)}")
    N, rep = args.samples, args.repeat
    print(
        f"tdofdi end to end, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{len(os.sched_getaffinity(0))} cores, best of {rep}"
    )
    prefault()
    model, _ = bench_model(6)
    with Workdir() as d:
        th = calibrate(
            write(synthetic_log(model, 60_000, seed=1), d / "cal.csv"), d / "th.json", []
        )
        log = synthetic_log(model, N)
        uses_csv = {"csv", "residuals", "scaling", "events"} & set(only)
        csv = write(log, d / "log.csv") if uses_csv else None
        detect = [*TDOFDI, "detect", "--thresholds", str(th), "--format", "jsonl"]
        if "csv" in only:
            t_ours = timed([*detect, str(csv)], rep, env=ENV)
            t_base = timed(
                [sys.executable, "-c", f"import pandas; pandas.read_csv({str(csv)!r})"], rep
            )
            print(
                f"csv: detect on a {N}-sample 6-joint CSV log ({csv.stat().st_size / 1e6:.0f} MB)"
            )
            print(f"  tdofdi detect                 {t_ours:7.2f} s")
            print(f"  pandas.read_csv (baseline)    {t_base:7.2f} s")
            ratio_line("detect / read_csv", t_ours, t_base, "target <= 4, aim 2")
        if "residuals" in only:
            out = d / "res.csv"
            t_ours = timed([*TDOFDI, "residuals", str(csv), "-o", str(out)], rep, env=ENV)
            code = (
                f"import pandas; f = pandas.read_csv({str(csv)!r}); "
                f"f.to_csv({str(d / 'pd.csv')!r}, index=False)"
            )
            t_base = timed([sys.executable, "-c", code], rep)
            print(f"residuals: CSV in ({N} samples), CSV out ({out.stat().st_size / 1e6:.0f} MB)")
            print(f"  tdofdi residuals              {t_ours:7.2f} s")
            print(f"  pandas read_csv + to_csv      {t_base:7.2f} s")
            ratio_line("residuals / (read_csv + to_csv)", t_ours, t_base, "target <= 1, aim 0.5")
        if "mcap" in only:
            t0 = time.perf_counter()
            bag = write(log, d / "log.mcap")
            made = time.perf_counter() - t0
            t_ours = timed([*detect, str(bag)], rep, env=ENV)
            best, deser = float("inf"), float("inf")
            for _ in range(rep):
                t0 = time.perf_counter()
                p = _run([sys.executable, "-c", ROSBAGS_DESERIALISE, str(bag)])
                best = min(best, time.perf_counter() - t0)
                count, only_deser = p.stdout.split()
                deser = min(deser, float(only_deser))
            print(
                f"mcap: detect on a ROS 2 MCAP bag, {count} messages "
                f"({bag.stat().st_size / 1e6:.0f} MB, written in {made:.0f} s)"
            )
            print(f"  tdofdi detect                 {t_ours:7.2f} s")
            print(f"  rosbags, read + deserialise   {best:7.2f} s")
            print(f"  rosbags, deserialise only     {deser:7.2f} s")
            ratio_line("detect / rosbags read + deserialise", t_ours, best, "target <= 0.5")
            ratio_line("detect / rosbags deserialise only", t_ours, deser, "target <= 0.5")
        if "memory" in only:
            m7, opts7 = bench_model(7)
            th7 = calibrate(
                write(synthetic_log(m7, 60_000, seed=1), d / "cal7.csv"), d / "th7.json", opts7
            )
            t0 = time.perf_counter()
            hour = write(synthetic_log(m7, args.hour_samples), d / "hour.csv")
            made = time.perf_counter() - t0
            t_ours, rss = peak_rss(
                [*TDOFDI, "detect", "--thresholds", str(th7), *opts7, str(hour)], env=ENV
            )
            t_base, rss_base = peak_rss(
                [sys.executable, "-c", f"import pandas; pandas.read_csv({str(hour)!r})"]
            )
            print(
                f"memory: 1 h at 1 kHz, 7 joints ({args.hour_samples} samples, "
                f"{hour.stat().st_size / 1e6:.0f} MB CSV, written in {made:.0f} s)"
            )
            print(
                f"  tdofdi detect                 {t_ours:7.2f} s  peak RSS {rss:7.0f} MiB (< 2048)"
            )
            print(f"  pandas.read_csv               {t_base:7.2f} s  peak RSS {rss_base:7.0f} MiB")
        if "scaling" in only:
            sizes = [N // 4, N // 2, N]
            times = []
            for k in sizes:
                path = csv if k == N else write(synthetic_log(model, k), d / f"log{k}.csv")
                times.append(timed([*detect, str(path)], rep, env=ENV))
            # t = a + b N through the two smaller sizes, checked at the largest
            b = (times[1] - times[0]) / (sizes[1] - sizes[0])
            a = times[0] - b * sizes[0]
            print("scaling: detect on CSV logs of three sizes")
            for k, t in zip(sizes, times):
                print(f"  {k:8d} samples {t:7.2f} s   line a + bN predicts {a + b * k:6.2f} s")
            print(
                f"  a = {a:.2f} s (start-up), b = {b * 1e6:.2f} µs/sample; "
                f"largest size off the line by {100 * (times[2] / (a + b * sizes[2]) - 1):+.0f}%"
            )
        k, count = N // 2, 8
        if {"jobs", "dask"} & set(only):
            logs = [
                str(write(synthetic_log(model, k, seed=10 + i), d / f"j{i}.csv"))
                for i in range(count)
            ]
        if "jobs" in only:
            cores = len(os.sched_getaffinity(0))
            t1 = timed([*detect, "--jobs", "1", *logs], rep, env=ENV)
            tn = timed([*detect, "--jobs", str(cores), *logs], rep, env=ENV)
            print(f"jobs: detect over {count} CSV logs of {k} samples")
            print(f"  --jobs 1                      {t1:7.2f} s")
            print(f"  --jobs {cores}                      {tn:7.2f} s   speed-up {t1 / tn:.2f}x")

        if "events" in only:
            faulty = write(with_torque_pulses(log), d / "events.csv")
            p = _run([*detect, str(faulty)], ok=(1,))
            report = json.loads(p.stdout)
            events = len(report["faults"]) + len(report["alarms"])
            t_events = timed([*detect, str(faulty)], rep, env=ENV)
            t_none = timed([*detect, str(csv)], rep, env=ENV)
            t_base = timed(
                [sys.executable, "-c", f"import pandas; pandas.read_csv({str(faulty)!r})"], rep
            )
            print(f"events: detect on the {N}-sample CSV log with {events} events, and without")
            print(f"  tdofdi detect, {events:3d} events         {t_events:7.2f} s")
            print(f"  tdofdi detect, no event           {t_none:7.2f} s")
            print(f"  pandas.read_csv (baseline)    {t_base:7.2f} s")
            ratio_line("detect with events / read_csv", t_events, t_base, "target <= 4, aim 2")
            ratio_line("detect with events / without", t_events, t_none, "aim 1")
            print(f"  per event: {(t_events - t_none) / max(events, 1) * 1e3:.2f} ms")
            p = _run([sys.executable, "-c", DETECT_STAGE, str(th), str(faulty), str(csv)])
            (d_events, _), (d_none, _) = [
                map(float, line.split()) for line in p.stdout.split("\n")[:2]
            ]
            print("  detection stage alone, in memory (best of 3):")
            print(
                f"    {events:3d} events {d_events:6.3f} s, no event {d_none:6.3f} s, per event "
                f"{(d_events - d_none) / max(events, 1) * 1e3:.2f} ms"
            )
        if "rss" in only:
            base = args.rss_samples
            print(f"rss: peak RSS of tdofdi detect on 6-joint CSV logs, 1x/4x/16x {base} samples")
            peaks, res_peaks, event_peaks, lasting_peaks = [], [], [], []
            for x in (1, 4, 16):
                path = write(synthetic_log(model, base * x), d / f"rss{x}.csv")
                t_ours, rss = peak_rss([*detect, str(path)], env=ENV)
                out = d / f"rss{x}.res.csv"
                t_res, rss_res = peak_rss(
                    [*TDOFDI, "residuals", str(path), "-o", str(out)], env=ENV
                )
                out.unlink()
                t_base, rss_base = peak_rss(
                    [sys.executable, "-c", f"import pandas; pandas.read_csv({str(path)!r})"]
                )
                peaks.append(rss)
                res_peaks.append(rss_res)
                print(
                    f"  {x:2d}x {base * x:9d} samples ({path.stat().st_size / 1e6:5.0f} MB): "
                    f"detect {t_ours:6.2f} s, peak {rss:6.0f} MiB;  residuals {t_res:6.2f} s, "
                    f"peak {rss_res:6.0f} MiB;  pandas.read_csv {t_base:6.2f} s, peak "
                    f"{rss_base:6.0f} MiB"
                )
                if x >= 4:  # a fault every 5 s: 4x the events in a 4x longer log
                    faulty = write(
                        with_torque_pulses(synthetic_log(model, base * x), every=5.0),
                        d / "rss-events.csv",
                    )
                    t_ev, rss_ev = peak_rss([*detect, str(faulty)], env=ENV)
                    event_peaks.append(rss_ev)
                    print(
                        f"      with a recurring fault: detect {t_ev:6.2f} s, peak "
                        f"{rss_ev:6.0f} MiB"
                    )
                    faulty.unlink()
                    lasting = synthetic_log(model, base * x)
                    lasting.torque[:, 1] += 30.0  # from the first sample to the last
                    faulty = write(lasting, d / "rss-lasting.csv")
                    t_ev, rss_ev = peak_rss([*detect, str(faulty)], env=ENV)
                    lasting_peaks.append(rss_ev)
                    print(
                        f"      with a fault lasting the whole log: detect {t_ev:6.2f} s, peak "
                        f"{rss_ev:6.0f} MiB"
                    )
                    faulty.unlink()
                path.unlink()
            for what, p in (("a fault every 5 s", event_peaks), ("a lasting fault", lasting_peaks)):
                print(f"  detect, {what}: peak 16x / 4x {p[1] / p[0]:.2f} (target <= 1.3)")
            for what, p in (("detect", peaks), ("residuals", res_peaks)):
                print(
                    f"  {what}: peak 4x / 1x {p[1] / p[0]:.2f}, 16x / 4x {p[2] / p[1]:.2f} "
                    f"(target <= 1.3); largest peak {p[2] * 2**20 / 1e6:.0f} MB (target < 600)"
                )
        if "mcap-rss" in only:
            mcap_rss_section(model, d, detect, args.rss_samples, args.baseline)
        if "dask" in only:
            dask_section(detect, logs, k, rep)


def mcap_rss_section(model, d: Path, detect: list[str], base: int, baseline: str | None) -> None:
    """Peak RSS of detect on MCAP logs of 1x, 4x, 16x ``base`` samples, beside the same logs
    as CSV (and ``baseline``'s detect on the MCAP logs)."""
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"mcap-rss: peak RSS of tdofdi detect on 6-joint logs, 1x/4x/16x {base} samples")
    print(f"  load average at the start {load}")
    if baseline:
        print(f"  baseline: the tdofdi in {baseline}")
    peaks: dict[str, list[float]] = {"mcap": [], "csv": [], "baseline": []}
    for x in (1, 4, 16):
        log = synthetic_log(model, base * x)
        mcap, csv = write(log, d / f"m{x}.mcap"), write(log, d / f"m{x}.csv")
        del log
        t_m, rss_m = peak_rss([*detect, str(mcap)], env=ENV)
        t_c, rss_c = peak_rss([*detect, str(csv)], env=ENV)
        peaks["mcap"].append(rss_m)
        peaks["csv"].append(rss_c)
        line = (
            f"  {x:2d}x {base * x:9d} samples: MCAP ({mcap.stat().st_size / 1e6:4.0f} MB) "
            f"{t_m:6.2f} s, peak {rss_m:5.0f} MiB;  CSV ({csv.stat().st_size / 1e6:4.0f} MB) "
            f"{t_c:6.2f} s, peak {rss_c:5.0f} MiB"
        )
        if baseline:
            t_b, rss_b = peak_rss([*detect, str(mcap)], env=ENV, cwd=baseline)
            peaks["baseline"].append(rss_b)
            line += f";  baseline MCAP {t_b:6.2f} s, peak {rss_b:5.0f} MiB"
        print(line)
        mcap.unlink()
        csv.unlink()
    print(f"  load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for what, p in peaks.items():
        if p:
            print(
                f"  {what:8s}: peak 4x / 1x {p[1] / p[0]:.2f}, 16x / 4x {p[2] / p[1]:.2f} "
                f"(target <= 1.3); largest peak {p[2] * 2**20 / 1e6:.0f} MB (target < 600)"
            )


def dask_section(detect: list[str], logs: list[str], k: int, rep: int) -> None:
    """``--scheduler`` on a local cluster of 1 and 2 workers beside ``--jobs 1`` and ``2``."""
    try:
        from distributed import LocalCluster
    except ImportError:
        print("dask: skipped (pip install 'tdofdi[dask]')")
        return
    print(f"dask: detect over {len(logs)} CSV logs of {k} samples")
    for workers in (1, 2):
        t_jobs = timed([*detect, "--jobs", str(workers), *logs], rep, env=ENV)
        with LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            cmd = [*detect, "--scheduler", cluster.scheduler_address, *logs]
            # A first run warms the workers (imports, the model), as on a long-lived cluster.
            timed(cmd, 1, env=ENV)
            t_dask = timed(cmd, rep, env=ENV)
        print(
            f"  {workers} worker(s): --scheduler {t_dask:6.2f} s   --jobs {workers} "
            f"{t_jobs:6.2f} s   ratio {t_dask / t_jobs:.2f}"
        )


def _run(cmd, ok=(0,)):
    from _logs import run

    return run(cmd, ok=ok)


if __name__ == "__main__":
    main()
