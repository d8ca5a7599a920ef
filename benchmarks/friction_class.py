"""The issue-12 class of robot through the command line: a nominal URDF with no friction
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
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests import cli_acceptance as acc  # noqa: E402

UR5E = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
        "wrist_2_joint", "wrist_3_joint")  # fmt: skip
Q0 = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)
DQ = (0.8, -0.6, 0.7, 0.6, -0.8, 1.0)
# push at rest (peak N m over 0.3 s) and ramp (N m over 0.3 s) per joint: big joints 30-70 N m
PUSH = (50.0, 60.0, 40.0, 10.0, 8.0, 8.0)
RAMP = (40.0, 40.0, 30.0, 8.0, 6.0, 6.0)


def trajectory(rng: np.random.Generator, duration: tuple[float, float]) -> dict[str, Any]:
    q0 = np.array(Q0) + rng.uniform(-0.4, 0.4, 6)
    dq = np.array(DQ) * rng.uniform(0.4, 1.2, 6) * rng.choice([-1.0, 1.0], 6)
    return {"q0": tuple(q0), "dq": tuple(dq), "duration": float(rng.uniform(*duration))}


class Plant:
    def __init__(self, args: argparse.Namespace) -> None:
        self.T = args.T
        self.every = tuple(int(x) for x in args.every.split(","))
        self.coulomb = tuple(float(x) for x in args.coulomb.split(","))
        self.viscous = tuple(float(x) for x in args.viscous.split(","))
        self.quantum = args.quantum
        self.torque_noise = args.torque_noise
        self.friction_velocity = args.friction_velocity
        self.model = None

    def sim(self, path: Path, seed: int, faults: tuple[str, ...], traj: dict[str, Any]) -> Path:
        from tdofdi_cli.model import NominalModel
        from tdofdi_cli.simulate import SimConfig, simulate
        from tdofdi_cli.writers import write_log

        if path.exists():  # --keep DIR: the logs of an earlier run with the same arguments
            return path
        if self.model is None:
            self.model = NominalModel.load(robot="ur5e")
        cfg = SimConfig(
            robot="ur5e",
            sample_time=self.T,
            seed=seed,
            faults=faults,
            coulomb_friction=self.coulomb,
            viscous_friction=self.viscous,
            encoder_resolution=self.quantum,
            torque_noise=self.torque_noise,
            log_every=self.every,
            friction_velocity=self.friction_velocity,
            **traj,
        )
        write_log(simulate(cfg, self.model), path)
        return path


def cases(plant: Plant, folder: Path, seed: int) -> tuple[list[Path], dict[str, Any]]:
    rng = np.random.default_rng(seed)
    cal = []
    for i in range(8):
        traj = trajectory(rng, (1.5, 4.0))
        traj["hold"] = 1.0 if i % 2 else 0.3
        cal.append(plant.sim(folder / f"cal-{i}.csv", seed * 100 + i, (), traj))
    out: dict[str, Any] = {}
    for i in range(5):
        traj = trajectory(rng, (1.6, 3.0))
        traj["hold"] = 1.0
        p = plant.sim(folder / f"healthy-{i}.csv", seed * 100 + 20 + i, (), traj)
        out[f"healthy {i}"] = (p, acc.Truth(None, None, None, f"healthy {i}"))
    for j in range(3):
        for mode in ("push at rest", "ramp"):
            traj = trajectory(rng, (1.6, 2.0))
            sign = float(rng.choice([-1, 1]))
            if mode == "push at rest":
                traj["hold"] = 2.5
                onset = round((traj["duration"] + 0.8) / plant.T) * plant.T
                spec = f"actuator:{j + 1}:push={sign * PUSH[j]:g}/0.3@{onset:g}-{onset + 1.2:g}"
            else:
                traj["hold"] = 1.0
                onset = round(rng.uniform(0.5, 1.1) / plant.T) * plant.T
                spec = f"actuator:{j + 1}:ramp={sign * RAMP[j]:g}/0.3@{onset:g}"
            label = f"{UR5E[j]} {mode} ({spec})"
            p = plant.sim(
                folder / f"j{j + 1}-{mode.replace(' ', '-')}.csv",
                seed * 100 + 40 + 10 * j + len(out),
                (spec,),
                traj,
            )
            out[label] = (p, acc.Truth(UR5E[j], "actuator", onset, label))
    return cal, out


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
    plant = Plant(args)
    cal, outs = cases(plant, base, args.seed)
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
