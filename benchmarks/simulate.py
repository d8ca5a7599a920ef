"""Simulator speed: the paper's 5 s run at 1 kHz (closed loop, RK4 plant, default mismatch),
beside its floor in the same run: the same number of Pinocchio ABA calls on their own
(4 per RK4 substep), which the plant cannot do without.

The simulator's budget: the paper run under 10 s (measured about 1.5 s on an
idle core). This is a benchmark, not a test: absolute times drift with the machine's load.

    python benchmarks/simulate.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from tdofdi_cli.model import NominalModel
from tdofdi_cli.simulate.run import SimConfig, simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    nominal = NominalModel.load()
    best, result = float("inf"), None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        result = simulate(SimConfig(), model=nominal)
        best = min(best, time.perf_counter() - t0)
    assert result is not None
    calls = 4 * result.samples * result.substeps
    model = nominal.model
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.neutral(model) + rng.uniform(-1, 1, model.nq) * 0.1
    v, tau = rng.normal(size=model.nv), rng.normal(size=model.nv)
    floor = float("inf")
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)
        floor = min(floor, time.perf_counter() - t0)
    print(f"simulate, paper run ({result.samples} samples, {result.substeps} RK4 substeps each)")
    print(f"  simulate                 {best:7.2f} s   (budget < 10 s)")
    print(f"  {calls} pin.aba calls  {floor:7.2f} s   (the floor)")
    print(f"  simulate / floor         {best / floor:7.2f}")


if __name__ == "__main__":
    main()
