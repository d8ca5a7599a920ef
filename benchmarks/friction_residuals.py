"""What each ``--friction`` does to the healthy residual: calibrate on a folder's ``cal-*.csv``
(as ``tdofdi calibrate`` does, defaults otherwise), then on its ``healthy-*.csv`` (unseen
fault-free runs) the RMS and 99.9th percentile of |e| (the torque prediction error, demeaned
per log: the delayed estimate removes constants), of the per-sample torque residual r_tau and
of the slow channel s_tau, per joint, and the calibrated s_tau bound.

    python benchmarks/friction_residuals.py FOLDER [--robot R] [--frictions none,urdf,fit]

FOLDER: e.g. the ``sim-1ms`` folder that ``benchmarks/detection.py --keep DIR`` leaves, or the
one of ``benchmarks/friction_class.py --keep DIR``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tdofdi_cli.channels import prediction_error, statistics  # noqa: E402
from tdofdi_cli.pipeline import Analysis  # noqa: E402
from tdofdi_cli.settings import Settings  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--robot", default=None)
    ap.add_argument("--urdf", default=None)
    ap.add_argument("--frictions", default="none,urdf,fit")
    args = ap.parse_args()
    folder = Path(args.folder)
    cal = sorted(str(p) for p in folder.glob("cal-*.csv"))
    healthy = sorted(str(p) for p in folder.glob("healthy-*.csv"))
    print(f"# {folder}: {len(cal)} calibration logs, {len(healthy)} unseen healthy logs")
    for friction in args.frictions.split(","):
        s = replace(Settings(), robot=args.robot, urdf=args.urdf, friction=friction)
        th = Analysis(s).calibrate(cal)
        det = Analysis(s, thresholds=th)
        n = det.model.n
        e_all, r_all, s_all = [], [], []
        for path in healthy:
            jlog = det.read(path)
            res = det.residuals(jlog, detection=True)
            st = statistics(res)
            e = prediction_error(res)
            ok = np.isfinite(st).all(axis=1)
            e_all.append(e[ok] - np.nanmean(e[ok], axis=0))
            r_all.append(st[ok, n : 2 * n])
            s_all.append(st[ok, 3 * n : 4 * n])
        e, r, sl = (np.abs(np.vstack(x)) for x in (e_all, r_all, s_all))
        bound = np.maximum(-th.lower[3 * n : 4 * n], th.upper[3 * n : 4 * n])

        def row(name: str, x: np.ndarray) -> str:
            return f"   {name:16s} " + " ".join(f"{v:8.3g}" for v in x)

        print(f"\n## --friction {friction} (joints {', '.join(det.model.joints)})")
        print(row("e RMS", np.sqrt(np.mean(e**2, axis=0))))
        print(row("e p99.9", np.quantile(e, 0.999, axis=0)))
        print(row("r_tau RMS", np.sqrt(np.mean(r**2, axis=0))))
        print(row("r_tau p99.9", np.quantile(r, 0.999, axis=0)))
        print(row("s_tau p99.9", np.quantile(sl, 0.999, axis=0)))
        print(row("s_tau bound", bound))


if __name__ == "__main__":
    main()
