"""An independent decoder of written logs (pandas, mcap + mcap_ros2, rosbags' AnyReader): the
samples a log holds, read without tdofdi's reader, to compare written and checked-in logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tdofdi_cli.writers import COMMAND_TOPIC, JOINT_STATES_TOPIC


def _mcap_messages(path: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            yield channel.topic, message.log_time, decoded


def _rosbags_messages(path: Path):
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        for conn, log_time, raw in reader.messages(connections=reader.connections):
            yield conn.topic, log_time, reader.deserialize(raw, conn.msgtype)


def decode_samples(path: Path, fmt: str) -> dict[str, np.ndarray]:
    """The samples of a written log: ``time`` (s; int ns stamps for bags), ``names``,
    ``position``, ``torque``, ``velocity`` (None if absent), ``state_log``/``command_log``
    (log times, ns, bags only)."""
    if fmt == "csv":
        import pandas as pd

        frame = pd.read_csv(path)
        names = [c[4:] for c in frame.columns if c.startswith("pos.")]
        vel = [f"vel.{j}" for j in names]
        return {
            "time": frame["time"].to_numpy(),
            "names": names,
            "position": frame[[f"pos.{j}" for j in names]].to_numpy(),
            "torque": frame[[f"tau.{j}" for j in names]].to_numpy(),
            "velocity": frame[vel].to_numpy() if vel[0] in frame.columns else None,
        }
    if fmt == "mcap":
        messages = list(_mcap_messages(path))
    elif fmt == "rosbag2-mcap":
        # the storage file directly with mcap, and the folder through rosbags
        (storage,) = Path(path).glob("*.mcap")
        messages = list(_mcap_messages(storage))
        again = list(_rosbags_messages(path))
        assert [(t, lt) for t, lt, _ in again] == [(t, lt) for t, lt, _ in messages]
    else:
        messages = list(_rosbags_messages(path))
    states = [(lt, m) for topic, lt, m in messages if topic == JOINT_STATES_TOPIC]
    commands = [(lt, m) for topic, lt, m in messages if topic == COMMAND_TOPIC]
    assert len(states) + len(commands) == len(messages)
    names = [list(m.name) for _, m in states]
    assert all(n == names[0] for n in names)
    velocity = np.array([list(m.velocity) for _, m in states])
    return {
        "time": np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states]),
        "names": names[0],
        "position": np.array([list(m.position) for _, m in states]),
        "torque": np.array([list(m.data) for _, m in commands]),
        "velocity": velocity if velocity.size else None,
        "state_log": np.array([lt for lt, _ in states]),
        "command_log": np.array([lt for lt, _ in commands]),
    }
