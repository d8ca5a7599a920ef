"""Rewrite any log as a host recorder would have written it (``tdofdi_cli/simulate/recorder.py``).

    python benchmarks/recorder.py IN OUT.csv [--recorder SPEC] [--seed N] [--urdf FILE |
        --robot NAME] [--joints A,B] [--columns MAP]

IN is read as tdofdi reads a log (any format; ``--columns`` as for the commands), its samples
taken as the controller's instants; OUT gets the rows a logger polling them at its own rate
and stamping them on receipt writes: ``--recorder`` as ``tdofdi simulate --recorder``
(``random``, the default, draws every setting from the class with ``--seed``). The recorder's
settings go to stderr. ``tests/hostclass.py`` uses the same transform for its draws.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tdofdi_cli.logs import read_log  # noqa: E402
from tdofdi_cli.model import NominalModel  # noqa: E402
from tdofdi_cli.simulate.recorder import Recorder, as_log, record  # noqa: E402
from tdofdi_cli.writers import write_log  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("source")
    ap.add_argument("output")
    ap.add_argument("--recorder", default="random")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robot", default=None)
    ap.add_argument("--urdf", default=None)
    ap.add_argument("--joints", default=None)
    ap.add_argument("--columns", default=None)
    ap.add_argument("--force", action="store_true")
    a = ap.parse_args()
    joints = tuple(a.joints.split(",")) if a.joints else None
    model = NominalModel.load(robot=a.robot, urdf=a.urdf, joints=joints)
    log = read_log(a.source, model.joints, columns=a.columns)
    rng = np.random.default_rng(a.seed)
    rec = Recorder.parse(a.recorder, rng)
    out = record(log.time, log.position, log.torque, None, rec, rng)
    write_log(as_log(out, model.joints, a.source), a.output, "csv", overwrite=a.force)
    print(f"{a.output}: {len(out.stamps)} rows; recorder {rec.spec}", file=sys.stderr)


if __name__ == "__main__":
    main()
