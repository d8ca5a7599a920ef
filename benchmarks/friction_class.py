"""The class of robot through the command line: a nominal URDF with no friction
(the built-in UR5e), a true robot with identified-size Coulomb friction on the big joints,
a sub-sampled logger (controller period T, logged every 5 or 6 periods: ~94 Hz at T = 2 ms),
4-decimal positions and noisy motor-current torques. Calibrate on fault-free runs, detect on
held-out healthy runs, pushes at rest and torque ramps, for each ``--friction`` (and, with
``--margins``, each margin), as a user runs it: files on disk, ``tdofdi calibrate`` /
``tdofdi detect`` with their defaults otherwise.

    python benchmarks/friction_class.py [--T 2e-3] [--every 5,6] [--coulomb 15,20,12,0.3,0.3,0.3]
        [--quantum 1e-4] [--frictions none,urdf,fit] [--margins 0.5] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import cli_acceptance as acc  # noqa: E402
from tests.cli_acceptance import UR5E, ClassPlant, class_cases  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--T", type=float, default=2e-3)
    ap.add_argument("--every", default="5,6")
    ap.add_argument("--coulomb", default="15,20,12,0.3,0.3,0.3")
    ap.add_argument("--viscous", default="2,3,2,0.3,0.3,0.3")
    # the true plant's v_ε: wider than the model's default 0.01 (and not one of the fit's
    # candidates); a stiff Coulomb term on the light wrist joints costs RK4 substeps
    ap.add_argument("--friction-velocity", type=float, default=0.03)
    ap.add_argument("--quantum", type=float, default=1e-4)
    ap.add_argument("--torque-noise", type=float, default=0.5)
    ap.add_argument("--frictions", default="none,urdf,fit")
    ap.add_argument("--margins", default="")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep", default=None)
    args = ap.parse_args()
    base = Path(args.keep or tempfile.mkdtemp(prefix="tdofdi-friction-"))
    base.mkdir(parents=True, exist_ok=True)
    plant = ClassPlant(
        T=args.T,
        every=tuple(int(x) for x in args.every.split(",")),
        coulomb=tuple(float(x) for x in args.coulomb.split(",")),
        viscous=tuple(float(x) for x in args.viscous.split(",")),
        quantum=args.quantum,
        torque_noise=args.torque_noise,
        friction_velocity=args.friction_velocity,
    )
    cal, outs = class_cases(plant, base, args.seed)
    print(f"# UR5e URDF (no friction), true F_c {args.coulomb} N m, B {args.viscous}, "
          f"T {args.T * 1e3:g} ms logged every {args.every}, quantum {args.quantum:g} rad, "
          f"torque noise {args.torque_noise:g} N m, seed {args.seed}")  # fmt: skip
    margins = [m for m in args.margins.split(",") if m]
    for friction in args.frictions.split(","):
        for margin in margins or [None]:
            opts = ["--robot", "ur5e", "--friction", friction]
            if margin is not None:
                opts += ["--margin", margin]
            th = base / f"th-{friction}-{margin}.json"
            data, err = acc.calibrate(cal, th, *opts)
            o = acc.outcomes(th, outs)
            good = sum(x.correct and not x.false_alarm for x in o)
            fa = sum(len(x.report.get("faults") or []) for x in o if x.truth.joint is None)
            print(f"\n## --friction {friction}" + (f" --margin {margin}" if margin else "")
                  + f": right {good}/{len(o)}, false faults on healthy {fa}")  # fmt: skip
            fit = data["config"]["observer"].get("friction_fit")
            if fit:
                print("   fitted F_c " + ",".join(f"{x:.3g}" for x in fit["coulomb"])
                      + "  B " + ",".join(f"{x:.3g}" for x in fit["viscous"])
                      + "  v_eps " + ",".join(f"{x:g}" for x in fit["velocity"]))  # fmt: skip
            s = data["components"]
            for g in ("r_tau", "f_tau", "s_tau"):
                idx = [s.index(f"{g}.{j}") for j in UR5E[:3]]
                print(f"   {g} upper (j1-3): " + ", ".join(f"{data['upper'][i]:.3g}" for i in idx))
            for x in o:
                d = "" if x.delay is None else f"  delay {1e3 * x.delay:.0f} ms"
                ch = x.first.get("channel") if x.first else None
                print("   " + acc.summary([x]) + d + (f" [{ch}]" if ch else ""))


if __name__ == "__main__":
    main()
