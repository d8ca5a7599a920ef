"""fixtures/: regenerating them gives numerically the same logs; they are small and complete."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.writers import format_for

from .readback import decode_samples

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _script():
    spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _format(name: str) -> str:
    args = _script().FIXTURES[name]
    return args[args.index("--format") + 1] if "--format" in args else format_for(name)


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("fixtures")
    _script().make_fixtures(out)
    return out


def test_regenerated_fixtures_are_the_same(regenerated):
    names = list(_script().FIXTURES)
    for name in names:
        fmt = _format(name)
        old = decode_samples(FIXTURES / name, fmt)
        new = decode_samples(regenerated / name, fmt)
        assert old.keys() == new.keys()
        for key, value in old.items():
            if value is None or key == "names":
                assert new[key] == value, (name, key)
            elif np.issubdtype(np.asarray(value).dtype, np.integer):
                np.testing.assert_array_equal(new[key], value, err_msg=f"{name} {key}")
            else:
                # the same doubles here; the tolerance leaves room for another build's last bits
                np.testing.assert_allclose(
                    new[key], value, rtol=1e-9, atol=1e-9, err_msg=f"{name} {key}"
                )
    truths = sorted(p.name for p in FIXTURES.glob("*.truth.json"))
    assert truths == sorted(p.name for p in regenerated.glob("*.truth.json"))
    for name in truths:
        assert json.loads((FIXTURES / name).read_text()) == json.loads(
            (regenerated / name).read_text()
        )


def test_every_format_and_the_same_run_in_each():
    names = _script().FIXTURES
    formats = {_format(n) for n in names}
    assert formats == {"csv", "mcap", "bag", "rosbag2-sqlite3", "rosbag2-mcap"}
    same = [n for n in names if n.startswith("healthy_a")]
    assert sorted(_format(n) for n in same) == sorted(formats)
    ref = decode_samples(FIXTURES / "healthy_a.csv", "csv")
    for name in same:
        got = decode_samples(FIXTURES / name, _format(name))
        np.testing.assert_array_equal(got["position"], ref["position"], err_msg=name)
        np.testing.assert_array_equal(got["torque"], ref["torque"], err_msg=name)


def test_fixtures_are_small_and_documented():
    files = [p for p in FIXTURES.rglob("*") if p.is_file()]
    real = FIXTURES / "real"  # vendored real recordings: their own budget, README and licence
    assert sum(p.stat().st_size for p in files if real not in p.parents) < 5 * 2**20
    assert sum(p.stat().st_size for p in files if real in p.parents) < 4 * 2**20
    for folder in (real / "panda", real / "kinova_gen3"):
        assert (folder / "README.md").is_file() and len(list(folder.glob("*.csv.gz"))) >= 1
        assert (folder / "COPYING").is_file() or (folder / "LICENSE").is_file(), folder
    readme = (FIXTURES / "README.md").read_text()
    for name in _script().FIXTURES:
        assert f"`{name}" in readme, name
        assert (FIXTURES / name).exists(), name


def test_fault_fixtures_truth():
    drift = json.loads((FIXTURES / "sensor_drift_j5.truth.json").read_text())["faults"]
    assert [(f["joint"], f["type"], f["onset_offset"]) for f in drift] == [
        ("joint5", "sensor", 0.8)
    ]
    null = json.loads((FIXTURES / "actuator_null_j5.truth.json").read_text())["faults"]
    assert [(f["joint"], f["type"], f["onset_offset"]) for f in null] == [
        ("joint5", "actuator", 0.5)
    ]
