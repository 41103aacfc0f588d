"""Bags written with rosbags alone (no project code), for the replay tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

FS = 51200.0
BLOCK = 1024


def info_json(names: list[str] | tuple[str, ...], fs: float = FS, block: int = BLOCK) -> str:
    """Return the ``daq/info`` JSON of a file source with ``names`` (tach in V, others m/s^2)."""
    channels = [{'name': n, 'unit': 'V' if n == 'tach' else 'm/s^2'} for n in names]
    return json.dumps(
        {'sample_rate_hz': fs, 'block_size': block, 'source': 'file', 'channels': channels}
    )


def synthetic_stream(seconds: float, rpm: float, amplitude: float = 2.0, seed: int = 0):
    """accel_x = amplitude cos(36 theta) + noise, a 1/rev tach; returns (names, samples)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FS) // BLOCK * BLOCK
    theta = 2 * np.pi * rpm / 60 * np.arange(n) / FS
    accel = amplitude * np.cos(36 * theta) + 0.05 * rng.standard_normal(n)
    tach = np.where(np.mod(theta / (2 * np.pi), 1.0) < 0.04, 5.0, 0.0)
    return ['accel_x', 'tach'], np.column_stack([accel, tach]).astype('<f4')


def write_bag(
    path: Path,
    names,
    samples,
    *,
    info: bool = True,
    info_after_blocks: int = 0,
    drop_blocks=(),
    extra_type: bool = False,
    storage=StoragePlugin.MCAP,
) -> None:
    """Write daq/info + daq/frames (and optionally a custom-typed topic) with rosbags only.

    ``info_after_blocks`` logs daq/info after that many frames (as a recorder that met the
    latched sample late would), instead of before the first.
    """
    store = get_typestore(Stores.ROS2_KILTED)
    if extra_type:
        store.register(get_types_from_msg('float64 level\n', 'pump_lab/msg/Level'))
    PointCloud2 = store.types['sensor_msgs/msg/PointCloud2']
    PointField = store.types['sensor_msgs/msg/PointField']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    String = store.types['std_msgs/msg/String']
    t0 = 1_700_000_000 * 10**9
    with Writer(path, version=8, storage_plugin=storage) as writer:
        frames = writer.add_connection(
            '/gerotor/daq/frames', PointCloud2.__msgtype__, typestore=store
        )
        text = info_json(names)
        info_conn = (
            writer.add_connection('/gerotor/daq/info', String.__msgtype__, typestore=store)
            if info
            else None
        )

        def write_info(log_ns: int) -> None:
            if info_conn is not None:
                data = store.serialize_cdr(String(data=text), String.__msgtype__)
                writer.write(info_conn, log_ns, data)

        if not info_after_blocks:
            write_info(t0 - 1)
        if extra_type:
            Level = store.types['pump_lab/msg/Level']
            level_conn = writer.add_connection('/lab/level', 'pump_lab/msg/Level', typestore=store)
            writer.write(
                level_conn, t0, store.serialize_cdr(Level(level=1.0), 'pump_lab/msg/Level')
            )
        fields = [
            PointField(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(names)
        ]
        for k in range(samples.shape[0] // BLOCK):
            if k in drop_blocks:
                continue
            stamp = t0 + round(k * BLOCK * 1e9 / FS)
            if info_after_blocks and k == info_after_blocks:
                write_info(stamp - 1)
            block = np.ascontiguousarray(samples[k * BLOCK : (k + 1) * BLOCK])
            header = Header(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id='lab')
            msg = PointCloud2(
                header=header,
                height=1,
                width=BLOCK,
                fields=fields,
                is_bigendian=False,
                point_step=4 * len(names),
                row_step=4 * len(names) * BLOCK,
                data=block.view(np.uint8).ravel(),
                is_dense=True,
            )
            writer.write(frames, stamp, store.serialize_cdr(msg, PointCloud2.__msgtype__))


def write_stream_bag(
    path: Path, info_json: str, names, stamped_blocks, t0_ns: int, encoder_step: int = 0
) -> Path:
    """Write ``daq/info`` and stamped ``daq/frames`` blocks (n, channels) with rosbags only.

    ``stamped_blocks`` yields (stamp in ns, float32 block) or (stamp, block, encoder angles
    at the block's samples); ``daq/info`` is logged at ``t0_ns - 1``. With ``encoder_step``
    every that many samples an ``encoder/joint_states`` reading of ``input_shaft`` is
    logged, stamped on the DAQ clock, as the sim_rig node publishes it.
    """
    store = get_typestore(Stores.ROS2_KILTED)
    pc2 = store.types['sensor_msgs/msg/PointCloud2']
    field = store.types['sensor_msgs/msg/PointField']
    header = store.types['std_msgs/msg/Header']
    stamp_t = store.types['builtin_interfaces/msg/Time']
    string = store.types['std_msgs/msg/String']
    fields = [field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(names)]
    step = 4 * len(names)
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        info = writer.add_connection('/gerotor/daq/info', 'std_msgs/msg/String', typestore=store)
        frames = writer.add_connection(
            '/gerotor/daq/frames', 'sensor_msgs/msg/PointCloud2', typestore=store
        )
        writer.write(
            info, t0_ns - 1, store.serialize_cdr(string(data=info_json), 'std_msgs/msg/String')
        )
        fs = json.loads(info_json)['sample_rate_hz']
        joint = store.types['sensor_msgs/msg/JointState']
        encoder = None
        if encoder_step:
            encoder = writer.add_connection(
                '/gerotor/encoder/joint_states', 'sensor_msgs/msg/JointState', typestore=store
            )
        index = 0
        for stamp, block, *angles in stamped_blocks:
            if encoder is not None and angles:
                for k in range(-index % encoder_step, block.shape[0], encoder_step):
                    t = stamp + round(k * 1e9 / fs)
                    reading = joint(
                        header=header(stamp=stamp_t(sec=t // 10**9, nanosec=t % 10**9), frame_id='lab'),
                        name=['input_shaft'], position=np.array([angles[0][k]]),
                        velocity=np.zeros(0), effort=np.zeros(0),
                    )  # fmt: skip
                    writer.write(
                        encoder, t, store.serialize_cdr(reading, 'sensor_msgs/msg/JointState')
                    )
            index += block.shape[0]
            block = np.ascontiguousarray(block, dtype='<f4')
            msg = pc2(header=header(stamp=stamp_t(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id='lab'),
                      height=1, width=block.shape[0], fields=fields, is_bigendian=False, point_step=step,
                      row_step=step * block.shape[0], data=block.view(np.uint8).ravel(), is_dense=True)  # fmt: skip
            writer.write(frames, stamp, store.serialize_cdr(msg, 'sensor_msgs/msg/PointCloud2'))
    return path


def write_rig_bag(
    rig, seconds: float, path: Path, settle_s: float = 0.0, encoder_rate_hz: float = 0.0
) -> Path:
    """Record ``seconds`` of a :class:`~gerotor_ros.core.rig.simulated.SimulatedRig` into a contract bag.

    The first ``settle_s`` are simulated and dropped; with ``encoder_rate_hz`` the encoder's
    readings (the rig's quantised input-shaft angle) are logged too.
    """
    info = rig.stream_info()
    fs = info.sample_rate_hz
    t0 = 1_760_000_000 * 10**9
    for _ in range(int(round(settle_s * fs / info.block_size))):
        rig.next_block()
    step = round(fs / encoder_rate_hz) if encoder_rate_hz else 0

    def blocks():
        for _ in range(int(seconds * fs / info.block_size)):
            stamp = t0 + round(rig.next_index * 1e9 / fs)
            block = rig.next_block()
            yield stamp, block.samples, block.truth['encoder_rad']

    return write_stream_bag(path, info.to_json(), info.channel_names, blocks(), t0, step)
