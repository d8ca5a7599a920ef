"""Residual export core: the MCAP layout without thresholds or report, and the schemas."""

from __future__ import annotations

import io
import json

import numpy as np

from tdofdi_cli.export import export_format, residual_schemas, write_residuals_mcap
from tdofdi_cli.observer import Residuals


def small_residuals(start_time=100.0):
    values = np.arange(20.0).reshape(5, 4) * 1e-3
    values[0] = np.nan
    return Residuals(
        joints=("a", "b"),
        time=np.arange(5) * 0.01,
        start_time=start_time,
        sample_time=0.01,
        values=values,
        grid=np.arange(5),
    )


def test_mcap_residuals_only():
    from mcap.reader import make_reader

    buf = io.BytesIO()
    counts = write_residuals_mcap(small_residuals(), buf)
    assert counts == {"/tdofdi/residuals": 4}
    buf.seek(0)
    reader = make_reader(buf)
    summary = reader.get_summary()
    assert [c.topic for c in summary.channels.values()] == ["/tdofdi/residuals"]
    msgs = [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages()]
    assert [t for t, _ in msgs] == [
        100_010_000_000,
        100_020_000_000,
        100_030_000_000,
        100_040_000_000,
    ]
    assert msgs[0][1] == {
        "time": 100.01,
        "r_pos": {"a": 0.004, "b": 0.005},
        "r_tau": {"a": 0.006, "b": 0.007},
    }


def test_schemas_describe_every_joint_and_component():
    schemas = residual_schemas(("a", "b"), ["r_pos", "r_tau"])
    res = schemas["/tdofdi/residuals"]["properties"]
    assert set(res) == {"time", "r_pos", "r_tau", "over"}
    assert set(res["r_pos"]["properties"]) == {"a", "b"}
    assert "rad" in res["r_pos"]["description"] and "N m" in res["r_tau"]["description"]


def test_format_by_extension():
    assert export_format("x.MCAP") == "mcap"
    assert export_format("x.csv") == export_format("x.txt") == "csv"


def conforms(value, schema) -> bool:
    """A small JSON-schema check (object, number, string, array, enum): enough for ours."""
    kind = schema.get("type")
    if "enum" in schema and value not in schema["enum"]:
        return False
    if kind == "object":
        props = schema.get("properties", {})
        return isinstance(value, dict) and all(
            k in props and conforms(v, props[k]) for k, v in value.items()
        )
    if kind == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind == "string":
        return isinstance(value, str)
    if kind == "array":
        return isinstance(value, list) and all(conforms(v, schema["items"]) for v in value)
    return True


def test_every_message_conforms_to_its_channel_schema():
    from mcap.reader import make_reader

    from tdofdi_cli.detect import error_report
    from tdofdi_cli.thresholds import Thresholds

    res = small_residuals()
    th = Thresholds(res.names, -np.ones(4) * 0.01, np.ones(4) * 0.01, config={})
    report = error_report("x", "")  # the fields of a report, with one fault and one alarm
    fault = {
        "joint": "a",
        "type": "sensor",
        "onset_time": 100.02,
        "onset_offset": 0.02,
        "size": 0.001,
        "unit": "rad",
        "components": ["r_pos.a"],
    }
    report.update(faults=[fault], alarms=[{**fault, "joint": "b", "caused_by": "a"}])
    buf = io.BytesIO()
    counts = write_residuals_mcap(res, buf, th, report)
    assert counts == {"/tdofdi/residuals": 4, "/tdofdi/thresholds": 2, "/tdofdi/events": 2}
    buf.seek(0)
    reader = make_reader(buf)
    seen = set()
    for schema, channel, message in reader.iter_messages():
        body = json.loads(message.data)
        assert conforms(body, json.loads(schema.data)), (channel.topic, body)
        seen.add(channel.topic)
        if channel.topic == "/tdofdi/residuals":
            assert body["over"]["r_pos"]["b"] == body["r_pos"]["b"] / 0.01
    assert seen == set(counts)
    # log-time order across channels: an event at its onset, between the samples around it
    reader = make_reader(io.BytesIO(buf.getvalue()))
    times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
    assert times == sorted(times)
