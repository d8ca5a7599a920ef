"""Observer stage speed: batch path vs the per-sample reference path vs Pinocchio's floor.

Prints samples/s of each on the same in-memory log (6-joint PUMA 560) and the ratios, all
from one run on this machine:

- the batch path (``compute_residuals``) on ``--samples`` samples, paper defaults (gravity-only
  n̂, diagonal M̂) and the full model (full n̂ and M̂);
- the reference path (eq. 19 literally, one sample at a time) on ``--reference-samples`` of
  the same samples, extrapolated per sample (it is linear in samples and takes ~0.1 ms each);
- one ``rneaInParallel`` pass over the same configurations: a model-based residual needs at
  least the nominal terms once per sample, and Pinocchio's batched rnea is the floor for that;
- scaling: the batch path at three sizes, time per sample at each.

    python benchmarks/observer.py [--samples 600000] [--reference-samples 5000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _logs import bench_model, prefault, synthetic_log  # noqa: E402

from tdofdi_cli.observer import ObserverConfig, compute_residuals  # noqa: E402


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=600_000)
    ap.add_argument("--reference-samples", type=int, default=5_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    import pinocchio as pin

    prefault()
    N, Nref = args.samples, args.reference_samples
    model, _ = bench_model(6)
    paper = ObserverConfig()
    full = ObserverConfig(dynamics="full", inertia="full")
    log = synthetic_log(model, N, start_time=0.0)
    small = synthetic_log(model, Nref, start_time=0.0)
    compute_residuals(small, model, paper)  # warm up pools and imports
    compute_residuals(small, model, full)

    t_batch = best_of(lambda: compute_residuals(log, model, paper), args.repeat)
    t_full = best_of(lambda: compute_residuals(log, model, full), args.repeat)
    t_ref = best_of(lambda: compute_residuals(small, model, paper, method="reference"), 1)
    t_ref_full = best_of(lambda: compute_residuals(small, model, full, method="reference"), 1)

    qc = np.asfortranarray(model.configuration(log.position))
    zero = np.zeros((model.n, N), order="F")
    out = np.empty_like(zero)
    pool = pin.ModelPool(model.model, model.threads)
    t_rnea = best_of(
        lambda: pin.rneaInParallel(model.threads, pool, qc, zero, zero, out), args.repeat
    )

    sizes = [N // 4, N // 2, N]
    t_sizes = []
    for k in sizes:
        log_k = prefix(log, k)
        t_sizes.append(best_of(lambda: compute_residuals(log_k, model, paper), args.repeat))  # noqa: B023

    rate, rate_ref = N / t_batch, Nref / t_ref
    rate_full, rate_ref_full = N / t_full, Nref / t_ref_full
    print(f"observer stage, 6-joint PUMA 560, threads used: {model.threads}")
    print(f"{'path':44s} {'time s':>8s} {'samples/s':>12s}")
    row(f"batch, paper defaults, {N} samples", t_batch, N)
    row(f"batch, full n̂ and M̂, {N} samples", t_full, N)
    row(f"reference, paper defaults, {Nref} samples", t_ref, Nref)
    row(f"reference, full n̂ and M̂, {Nref} samples", t_ref_full, Nref)
    row(f"one rneaInParallel pass, {N} samples", t_rnea, N)
    print(f"batch / reference, paper defaults  {rate / rate_ref:8.1f} x   (target >= 50)")
    print(f"batch / reference, full model      {rate_full / rate_ref_full:8.1f} x")
    print(f"batch time / one rnea pass         {t_batch / t_rnea:8.2f}")
    met = "met" if rate >= 3e5 else "NOT met"
    print(f"target >= 300,000 samples/s (aim 1,000,000): {met}")
    print("scaling, batch path, paper defaults:")
    for k, t in zip(sizes, t_sizes):
        print(f"  {k:9d} samples  {t:7.3f} s  {t / k * 1e9:7.1f} ns/sample")


def prefix(log, k: int):
    """The first k samples of a log."""
    cut = ("time", "position", "torque", "grid")
    return log.__class__(**{**log.__dict__, **{f: getattr(log, f)[:k] for f in cut}})


def row(label: str, seconds: float, samples: int) -> None:
    print(f"{label:44s} {seconds:8.3f} {samples / seconds:12,.0f}")


if __name__ == "__main__":
    main()
