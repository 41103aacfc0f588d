"""``gerotor bag import``: a lab recording into a contract bag, at full speed, without ROS.

The file is read with the ``daq`` node's readers and ``channel_map`` syntax
(``name:unit:source[:scale[:sensitivity_mv]]``): WAV/FLAC, TDMS, CSV and MATLAB ``.mat``.
The bag holds ``daq/info`` (with the gear train when given), ``daq/frames`` stamped from the
file's start, and, when the speed is known (a constant, or a channel of the map that holds
the speed in rpm), ``encoder/joint_states`` readings of the input shaft every 10 ms, so
that the replay finds the shaft angle by itself.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import BagWriter, typestore
from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.sources import Source, SourceError, open_file, parse_channel_map
from gerotor_ros.topics import ENCODER_TOPIC, FRAMES_TOPIC, INFO_TOPIC

ENCODER_PERIOD_S = 0.01
"""Time between two encoder readings written for a known speed."""

START_NS = 1_000_000_000 * 10**9
"""Stamp of the first sample when the file carries no start time (2001-09-09)."""


@dataclass(frozen=True)
class ImportSummary:
    """What an import wrote."""

    bag: Path
    seconds: float
    blocks: int
    channels: list[str]
    sample_rate_hz: float
    encoder_readings: int
    notes: list[str] = field(default_factory=list)
    """What the reader noticed (a file shorter than its header says, ...)."""


def import_recording(
    path: Path | Sequence[Path],
    out: Path,
    channel_map: Sequence[str],
    *,
    sample_rate_hz: float = 0.0,
    block_size: int = 1024,
    speed_rpm: float = 0.0,
    speed_channel: str = '',
    teeth: Sequence[int] | None = None,
    rotor_lobes: int | None = None,
    storage: str = 'mcap',
) -> ImportSummary:
    """Write the recording at ``path`` as a contract bag at ``out``.

    Parameters
    ----------
    path : Path or sequence of Path
        WAV/FLAC, TDMS, CSV or MAT file; several files (same channels and rate) are
        joined one after the other into one continuous stream.
    out : Path
        Bag directory to create (must not exist).
    channel_map : sequence of str
        ``name:unit:source[:scale[:sensitivity_mv]]`` per channel, as for the daq node.
    sample_rate_hz : float
        For files that do not carry their rate (CSV without ``time_s``, MAT without ``fs``).
    block_size : int
        Samples per ``daq/frames`` message.
    speed_rpm : float
        Constant input speed (rpm), written as encoder readings; 0 = unknown.
    speed_channel : str
        A channel of the map that holds the input speed in rpm: written as encoder readings
        (its integral) instead of a data channel.
    teeth, rotor_lobes : optional
        The gear train (input, idle, output teeth; lobes), written into ``daq/info``.
    storage : str
        ``mcap`` or ``sqlite3``.

    Raises
    ------
    BagError
        If the file cannot be read with that map, or the bag cannot be written.
    """
    if block_size < 1:
        raise BagError(f'block size must be at least 1, got {block_size}')
    if not math.isfinite(sample_rate_hz) or sample_rate_hz < 0:
        raise BagError(
            f'sample rate must be a positive number of Hz (0: from the file), got {sample_rate_hz}'
        )
    if speed_rpm < 0 or not math.isfinite(speed_rpm):
        raise BagError(f'speed must be a positive number of rpm, got {speed_rpm}')
    with ExitStack() as opened:  # every file opened is closed, whatever goes wrong
        try:
            channels = parse_channel_map(list(channel_map))
            paths = [Path(path)] if isinstance(path, (str, Path)) else [Path(p) for p in path]
            sources: list[Source] = [
                opened.enter_context(open_file(p, channels, block_size, sample_rate_hz))
                for p in paths
            ]
        except SourceError as exc:
            raise BagError(str(exc)) from None
        return _write_bag(
            sources, out, paths, speed_rpm, speed_channel, teeth, rotor_lobes, storage
        )


def _write_bag(
    sources: Sequence[Source],
    out: Path,
    paths: Sequence[Path],
    speed_rpm: float,
    speed_channel: str,
    teeth: Sequence[int] | None,
    rotor_lobes: int | None,
    storage: str,
) -> ImportSummary:
    """Write the blocks of ``sources``, one after the other, as the bag at ``out``."""
    first = sources[0].info
    fs = first.sample_rate_hz
    block_size = first.block_size
    rates = {s.info.sample_rate_hz for s in sources}
    if len(rates) > 1:
        raise BagError(f'the files have different sample rates {sorted(rates)}: import them apart')
    channels = first.channels
    names = [c.name for c in channels]
    if speed_channel and speed_channel not in names:
        raise BagError(f'speed channel {speed_channel!r} is not in the channel map {names}')
    data_columns = [i for i, n in enumerate(names) if n != speed_channel]
    if not data_columns:
        raise BagError('the channel map has no data channel besides the speed')
    extra: dict[str, object] = {'file': ', '.join(str(p) for p in paths)}
    if teeth is not None:
        if len(teeth) != 3 or min(teeth) < 1:
            raise BagError(f'teeth are three positive numbers (input idle output), got {teeth}')
        extra['gear_teeth'] = [int(z) for z in teeth]
    if rotor_lobes is not None:
        extra['rotor_lobes'] = int(rotor_lobes)
    kept = [channels[i] for i in data_columns]
    info = StreamInfo(fs, block_size, tuple(kept), 'file', extra)
    try:  # the rules every node and the replay apply to daq/info
        StreamInfo.from_json(info.to_json())
    except SignalError as exc:
        raise BagError(f'the recording cannot make a valid stream: {exc}') from None
    if out.exists():
        raise BagError(f'{out} exists already; choose another output')
    # Written in a scratch directory beside ``out`` (the storage files are named after the
    # bag) and moved into place only when complete: a failed import leaves no bag.
    scratch = out.with_name(f'.{out.name}.importing')
    if scratch.exists():
        shutil.rmtree(scratch)  # a killed import's leftovers
    try:
        scratch.mkdir(parents=True)
        summary = _write_frames(
            sources, scratch / out.name, storage, info, names, data_columns, speed_rpm,
            speed_channel,
        )  # fmt: skip
        if summary.blocks == 0:
            raise BagError(f'{", ".join(str(p) for p in paths)}: no samples to import')
        (scratch / out.name).rename(out)
    except OSError as exc:
        raise BagError(f'cannot write {out}: {exc.strerror or exc}') from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return dataclasses.replace(summary, bag=out)


def _write_frames(
    sources: Sequence[Source],
    out: Path,
    storage: str,
    info: StreamInfo,
    names: list[str],
    data_columns: list[int],
    speed_rpm: float,
    speed_channel: str,
) -> ImportSummary:
    """Write ``daq/info``, the frames and the encoder readings into the bag ``out``."""
    fs = info.sample_rate_hz
    kept = list(info.channels)
    store = typestore()
    writer = BagWriter(out, storage)
    writer.add_topic(INFO_TOPIC, 'std_msgs/msg/String', latched=True)
    writer.add_topic(FRAMES_TOPIC, 'sensor_msgs/msg/PointCloud2')
    known_speed = speed_rpm > 0 or bool(speed_channel)
    if known_speed:
        writer.add_topic(ENCODER_TOPIC, 'sensor_msgs/msg/JointState')
    msgs = store.types
    string = msgs['std_msgs/msg/String']
    writer.write(
        INFO_TOPIC,
        START_NS - 1,
        store.serialize_cdr(string(data=info.to_json()), string.__msgtype__),
    )
    pc2, field = msgs['sensor_msgs/msg/PointCloud2'], msgs['sensor_msgs/msg/PointField']
    header_t, time_t = msgs['std_msgs/msg/Header'], msgs['builtin_interfaces/msg/Time']
    joint_t = msgs['sensor_msgs/msg/JointState']
    fields = [field(name=c.name, offset=4 * i, datatype=7, count=1) for i, c in enumerate(kept)]
    speed_col = names.index(speed_channel) if speed_channel else None
    index = 0
    blocks = 0
    readings = 0
    angle = 0.0
    next_reading = 0.0

    def stamp(ns: int) -> object:
        return time_t(sec=ns // 10**9, nanosec=ns % 10**9)

    try:
        for raw in (block for s in sources for block in s.blocks()):
            block = np.ascontiguousarray(raw[:, data_columns], dtype='<f4')
            n = block.shape[0]
            ns = START_NS + round(index * 1e9 / fs)
            msg = pc2(
                header=header_t(stamp=stamp(ns), frame_id='file'), height=1, width=n,
                fields=fields, is_bigendian=False, point_step=4 * len(kept),
                row_step=4 * len(kept) * n, data=block.view(np.uint8).reshape(-1), is_dense=True,
            )  # fmt: skip
            writer.write(FRAMES_TOPIC, ns, store.serialize_cdr(msg, pc2.__msgtype__))
            if known_speed:
                rpm = raw[:, speed_col] if speed_col is not None else np.full(n, speed_rpm)
                t = (index + np.arange(n)) / fs
                # The angle integrates the speed sample by sample; readings every 10 ms.
                steps = 2 * np.pi * rpm / 60 / fs
                theta = angle + np.concatenate([[0.0], np.cumsum(steps[:-1])])  # at t[k]
                while next_reading <= t[-1]:
                    k = min(int(round((next_reading - t[0]) * fs)), n - 1)
                    rns = START_NS + round(t[k] * 1e9)
                    omega = 2 * np.pi * rpm[k] / 60
                    js = joint_t(
                        header=header_t(stamp=stamp(rns), frame_id=''), name=['input_shaft'],
                        position=np.array([theta[k]]), velocity=np.array([omega]),
                        effort=np.array([], dtype=np.float64),
                    )  # fmt: skip
                    writer.write(ENCODER_TOPIC, rns, store.serialize_cdr(js, joint_t.__msgtype__))
                    readings += 1
                    next_reading += ENCODER_PERIOD_S
                angle = float(theta[-1] + steps[-1])
            index += n
            blocks += 1
    except SourceError as exc:
        raise BagError(str(exc)) from None
    finally:
        writer.close()
    notes = [note for s in sources for note in getattr(s, 'notes', [])]  # file readers
    return ImportSummary(out, index / fs, blocks, [c.name for c in kept], fs, readings, notes)
