"""One generated run written in every log format, with the rosbags and mcap writers.

The run: 3 joints, 1 kHz, 600 samples, epoch stamps. JointState messages list the joints in a
different (shuffled) order in every message and carry a measured effort that is *not* the
command; a distractor JointState topic (gripper) and a command topic published 0.2 ms after
each sample (log time) complete the bag.
"""

from __future__ import annotations

import json
import shutil

import numpy as np

JOINTS = ("shoulder", "elbow", "wrist")
N = 600
T = 0.001
T0_NS = 1_700_000_000_123_000_000
LATENCY_NS = 200_000  # command published 0.2 ms after its sample


def run_data(n: int = N):
    k = np.arange(n)
    t = k * T
    q = np.stack([0.5 * np.sin(2 * t + i) + 0.1 * i for i in range(3)], axis=1)
    v = np.stack([1.0 * np.cos(2 * t + i) for i in range(3)], axis=1)
    tau = np.stack([10 * np.sin(3 * t + i) + 5 * i for i in range(3)], axis=1)
    return t, q, v, tau


def run_messages(ros: int, n: int = N, skip=(), dup=(), swap=()):
    """(log_ns, topic, msgtype, fields) in log-time order; fields as plain python."""
    t, q, v, tau = run_data(n)
    rng = np.random.default_rng(7)
    out = []
    for k in range(n):
        if k in skip:
            continue
        stamp = T0_NS + k * 1_000_000
        order = rng.permutation(3)
        js = {
            "stamp": stamp,
            "name": [JOINTS[i] for i in order],
            "position": q[k, order],
            "velocity": v[k, order],
            "effort": tau[k, order] + 3.0,  # measured effort: not the command
        }
        out.append((stamp + 50_000, "/joint_states", "sensor_msgs/msg/JointState", js))
        if k % 10 == 0:
            grip = {
                "stamp": stamp,
                "name": ["finger_left", "finger_right"],
                "position": np.array([0.01, 0.01]),
                "velocity": np.zeros(2),
                "effort": np.zeros(2),
            }
            out.append(
                (stamp + 60_000, "/gripper/joint_states", "sensor_msgs/msg/JointState", grip)
            )
        out.append(
            (
                stamp + LATENCY_NS,
                "/effort_controller/commands",
                "std_msgs/msg/Float64MultiArray",
                {"data": tau[k].copy()},
            )
        )
        if k in dup:
            out.append((stamp + 70_000, "/joint_states", "sensor_msgs/msg/JointState", js))
    out.sort(key=lambda m: m[0])
    for a, b in swap:
        out[a], out[b] = out[b], out[a]
    return out


def rosbags_typestore(ros: int):
    """rosbags' message types of ROS ``ros`` (1: Noetic, 2: Humble)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if ros == 2 else Stores.ROS1_NOETIC)


def ros_message(ts, msgtype: str, f: dict, ros: int):
    """The rosbags message of ``msgtype`` with the fields ``f`` of :func:`run_messages`."""
    if msgtype.endswith("JointState"):
        Header = ts.types["std_msgs/msg/Header"]
        Time = ts.types["builtin_interfaces/msg/Time"]
        sec, nsec = divmod(f["stamp"], 1_000_000_000)
        if ros == 1:
            hdr = Header(seq=0, stamp=Time(sec=sec, nanosec=nsec), frame_id="base")
        else:
            hdr = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="base")
        return ts.types[msgtype](
            header=hdr,
            name=list(f["name"]),
            position=np.asarray(f["position"], float),
            velocity=np.asarray(f["velocity"], float),
            effort=np.asarray(f["effort"], float),
        )
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    Dim = ts.types["std_msgs/msg/MultiArrayDimension"]
    layout = Layout(dim=[Dim(label="joints", size=3, stride=3)], data_offset=0)
    return ts.types[msgtype](layout=layout, data=np.asarray(f["data"], float))


def write_mcap(path, encoding: str = "cdr", messages=None, **writer_options) -> None:
    from mcap.writer import Writer

    ros = 1 if encoding == "ros1" else 2
    ts = rosbags_typestore(ros)
    msgs = messages if messages is not None else run_messages(ros)
    with open(path, "wb") as fh:
        # small chunks: truncation loses little
        w = Writer(fh, **{"chunk_size": 4096, **writer_options})
        w.start(profile="ros2" if ros == 2 else "ros1", library="tests")
        chans = {}
        for _, topic, msgtype, _f in msgs:
            if topic in chans:
                continue
            if encoding == "json":
                sid = w.register_schema(name=msgtype, encoding="jsonschema", data=b"{}")
            else:
                name = msgtype if ros == 2 else msgtype.replace("/msg/", "/")
                text = ts.generate_msgdef(msgtype, ros_version=ros)[0]
                sid = w.register_schema(
                    name=name, encoding="ros2msg" if ros == 2 else "ros1msg", data=text.encode()
                )
            chans[topic] = w.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
        for seq, (log_ns, topic, msgtype, f) in enumerate(msgs):
            if encoding == "json":
                d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f.items()}
                if "stamp" in d:
                    s = d.pop("stamp")
                    d["header"] = {"stamp": {"sec": s // 10**9, "nanosec": s % 10**9}}
                data = json.dumps(d).encode()
            elif encoding == "ros1":
                data = ts.serialize_ros1(ros_message(ts, msgtype, f, 1), msgtype)
            else:
                data = ts.serialize_cdr(ros_message(ts, msgtype, f, 2), msgtype)
            w.add_message(
                chans[topic], log_time=log_ns, publish_time=log_ns, data=bytes(data), sequence=seq
            )
        w.finish()


def write_bag1(path, messages=None, compression: str | None = None) -> None:
    """A ROS 1 bag; ``compression`` (``"lz4"``, ``"bz2"``): its chunks compressed."""
    from rosbags.rosbag1 import Writer

    ts = rosbags_typestore(1)
    msgs = messages if messages is not None else run_messages(1)
    w = Writer(path)
    if compression is not None:
        w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    with w:
        conns = {}
        for log_ns, topic, msgtype, f in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(
                conns[topic], log_ns, ts.serialize_ros1(ros_message(ts, msgtype, f, 1), msgtype)
            )


def write_rosbag2(path, storage: str = "sqlite3", messages=None) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = rosbags_typestore(2)
    msgs = messages if messages is not None else run_messages(2)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conns = {}
        for log_ns, topic, msgtype, f in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], log_ns, ts.serialize_cdr(ros_message(ts, msgtype, f, 2), msgtype))


def write_csv(path, n: int = N) -> None:
    t, q, v, tau = run_data(n)
    cols = {"time": t + T0_NS * 1e-9}
    for i, j in enumerate(JOINTS):
        cols[f"pos.{j}"] = q[:, i]
    for i, j in enumerate(JOINTS):
        cols[f"tau.{j}"] = tau[:, i]
        cols[f"vel.{j}"] = v[:, i]
    import pandas as pd

    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.17g")


def write_rtde(path, n: int = N) -> None:
    t, q, v, tau = run_data(n)
    names = ["timestamp"] + [f"target_q_{i}" for i in range(3)]
    names += [f"actual_q_{i}" for i in range(3)] + [f"actual_qd_{i}" for i in range(3)]
    names += [f"target_moment_{i}" for i in range(3)]
    rows = [" ".join(names)]
    for k in range(n):
        vals = [t[k] + 100.0, *q[k], *q[k], *v[k], *tau[k]]
        rows.append(" ".join(f"{x:.17g}" for x in vals))
    path.write_text("\n".join(rows) + "\n")


def make(fmt: str, tmp_path):
    """Write the run in ``fmt``; returns the path to read."""
    if fmt == "csv":
        p = tmp_path / "run.csv"
        write_csv(p)
    elif fmt == "rtde":
        p = tmp_path / "run.txt"
        write_rtde(p)
    elif fmt.startswith("mcap-"):
        p = tmp_path / f"run-{fmt}.mcap"
        write_mcap(p, fmt.split("-")[1])
    elif fmt == "bag":
        p = tmp_path / "run.bag"
        write_bag1(p)
    elif fmt in ("rosbag2-sqlite3", "rosbag2-mcap"):
        p = tmp_path / fmt
        write_rosbag2(p, fmt.split("-")[1])
    elif fmt == "db3":
        d = tmp_path / "r2"
        write_rosbag2(d, "sqlite3")
        p = tmp_path / "bare.data"  # no telling extension: recognised by content
        shutil.copy(next(d.glob("*.db3")), p)
    else:
        raise AssertionError(fmt)
    return p


TOPIC_FORMATS = [
    "mcap-cdr",
    "mcap-ros1",
    "mcap-json",
    "bag",
    "rosbag2-sqlite3",
    "rosbag2-mcap",
    "db3",
]


def fixed_order_messages():
    """The run with the same name order in every message: the batch (fixed-layout) path."""
    out = []
    for ln, tp, mt, f in run_messages(2):
        if tp == "/joint_states":
            order = np.argsort([JOINTS.index(nm) for nm in f["name"]])
            order = order[[1, 2, 0]]  # one fixed order, not the model's
            f = {
                **f,
                "name": [f["name"][i] for i in order],
                **{k: f[k][order] for k in ("position", "velocity", "effort")},
            }
        out.append((ln, tp, mt, f))
    return out
