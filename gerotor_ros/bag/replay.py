"""Offline replay: read a bag and hand its messages to the monitors' pipeline.

``gerotor replay BAG --out DIR`` needs no ROS graph: it streams the bag (never loads it
whole) and feeds ``daq/info``, ``daq/frames`` and encoder readings, in log order, to a
:class:`~gerotor_ros.core.monitoring.pipeline.MonitoringPipeline`: the sequencer and the
processors of the live ``tsa``, ``band_rms`` and ``detector`` nodes, with their parameters
read from the same ``--params-file`` YAML files. :mod:`gerotor_ros.bag.model_compare`
estimates the operating point and runs the model; :mod:`gerotor_ros.bag.report` writes the
comparison.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import (
    BagContents,
    RawMessage,
    decode_frames,
    deserialize,
    read_messages,
    topic_types,
    typestore,
)
from gerotor_ros.core.diagnosis.features import FeatureRecorder
from gerotor_ros.core.errors import SignalError
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.core.monitoring.pipeline import (
    MonitoringPipeline,
    PipelineResult,
    analysed_channels,
)
from gerotor_ros.core.stream import StreamInfo, stamp_to_ns
from gerotor_ros.topics import ENCODER_TOPIC, FRAMES_TOPIC, INFO_TOPIC

ProgressCallback = Callable[[float, float], None]
"""Called with (seconds of stream replayed, seconds in the bag)."""

PROGRESS_BLOCKS = 500
"""Blocks between two progress reports."""


class BagDispatcher:
    """Decode the contract topics of a bag and feed them to a pipeline, in log order.

    ``recorder`` (optional) gets the same stream: the diagnosis's feature recorder.
    """

    def __init__(
        self,
        pipe: MonitoringPipeline,
        contents: BagContents,
        recorder: FeatureRecorder | None = None,
    ) -> None:
        self.pipe = pipe
        self.recorder = recorder
        self.contents = contents
        self.store = typestore()
        self._unknown: set[str] = set()

    def dispatch(self, msg: RawMessage) -> None:
        """Feed one message (other topics are counted by the reader and left alone)."""
        if msg.topic == INFO_TOPIC:
            self._info(msg)
        elif msg.topic == FRAMES_TOPIC:
            self._frames(msg)
        elif msg.topic == ENCODER_TOPIC:
            self._encoder(msg)
        elif msg.msgtype not in self.store.types and msg.topic not in self._unknown:
            self._unknown.add(msg.topic)
            self.contents.problems.append(
                f'topic {msg.topic}: unknown type {msg.msgtype}, ignored'
            )

    def _info(self, msg: RawMessage) -> None:
        try:
            info = StreamInfo.from_json(deserialize(msg, self.store).data)
        except (SignalError, BagError) as exc:
            self.pipe.add_problem('bad daq/info', f'daq/info at {msg.timestamp_ns} ns: {exc}')
            return
        self.pipe.add_info(info)
        if self.recorder is not None:
            self.recorder.add_info(info)

    def _frames(self, msg: RawMessage) -> None:
        try:
            stamp, names, block = decode_frames(msg.data)
        except BagError as exc:
            self.pipe.add_problem('malformed block', f'frame at {msg.timestamp_ns} ns: {exc}')
            return
        self.pipe.add_block(stamp, names, block)
        if self.recorder is not None:
            self.recorder.add_block(stamp, names, block)

    def _encoder(self, msg: RawMessage) -> None:
        try:
            js = deserialize(msg, self.store)
        except BagError as exc:
            self.pipe.add_problem('encoder', str(exc))
            return
        names = list(js.name)
        if 'input_shaft' in names and len(js.position) > names.index('input_shaft'):
            stamp = stamp_to_ns(js.header.stamp)
            theta = float(js.position[names.index('input_shaft')])
            self.pipe.add_encoder(stamp, theta)
            if self.recorder is not None:
                self.recorder.add_encoder(stamp, theta)


def replay_bag(
    bag: Path,
    progress: ProgressCallback | None = None,
    keep_frames: bool = False,
    jobs: int = 1,
    params: MonitoringParams | None = None,
    window_s: float = 0.0,
    recorder: FeatureRecorder | None = None,
) -> tuple[PipelineResult, BagContents]:
    """Run the monitors' pipeline on a bag; return its result and what the bag held.

    Parameters
    ----------
    bag : Path
        The bag directory (or one storage file).
    progress : callable, optional
        Called now and then with (seconds replayed, seconds in the bag).
    keep_frames : bool
        Keep every frame's features in ``result.frames`` / ``band_frames`` (memory grows
        with the bag); without it they are only summed into the channel summaries.
    jobs : int
        Analyse the channels in that many processes (each reads the bag and tracks the
        shaft angle itself; the channels are independent given it): the same results.
    params : MonitoringParams, optional
        The monitors' parameters (default: the nodes' defaults).
    window_s : float
        Also summarise the frames per window of this length (s; ``result.windows``).
    recorder : FeatureRecorder, optional
        Also fed the whole stream (for :func:`~gerotor_ros.core.diagnosis.diagnose`).

    Raises
    ------
    BagError
        If the bag has no usable ``daq/info`` for its frames, or no frames at all.
    """
    params = params if params is not None else MonitoringParams()
    jobs = max(1, jobs)
    if jobs > 1:
        return _replay_parallel(bag, progress, keep_frames, jobs, params, window_s, recorder)
    return _replay_part(bag, progress, keep_frames, (0, 1), params, window_s, recorder)


def _replay_part(
    bag: Path,
    progress: ProgressCallback | None,
    keep_frames: bool,
    part: tuple[int, int],
    params: MonitoringParams,
    window_s: float = 0.0,
    recorder: FeatureRecorder | None = None,
) -> tuple[PipelineResult, BagContents]:
    """Replay the channels of ``part`` (see :func:`part_channels`)."""
    contents = BagContents()
    encoders = ENCODER_TOPIC in topic_types(bag)
    pipe = MonitoringPipeline(
        params, keep_frames, part, encoder_available=encoders, window_s=window_s
    )
    dispatcher = BagDispatcher(pipe, contents, recorder)
    reported = 0
    for msg in read_messages(bag, contents=contents):
        dispatcher.dispatch(msg)
        blocks = pipe.sequencer.blocks
        if progress is not None and blocks - reported >= PROGRESS_BLOCKS:
            reported = blocks
            progress(pipe.processed_s, contents.duration_s)
    frames = contents.counts.get(FRAMES_TOPIC, 0)
    if not pipe.started:
        raise BagError(f'{bag} has no {INFO_TOPIC}: its {frames} frames cannot be interpreted')
    result = pipe.finish()
    if result.blocks == 0:
        raise BagError(f'{bag} has no usable {FRAMES_TOPIC} messages ({frames} in the bag)')
    return result, contents


def _replay_parallel(
    bag: Path,
    progress: ProgressCallback | None,
    keep_frames: bool,
    jobs: int,
    params: MonitoringParams,
    window_s: float,
    recorder: FeatureRecorder | None,
) -> tuple[PipelineResult, BagContents]:
    """Replay part 0 here (with the progress) and parts 1.. in worker processes; merge."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # No more processes than channels (a part without channels would only read).
    info = _first_info(bag)
    if info is not None:
        jobs = min(jobs, max(1, len(analysed_channels(params, info))))
    if jobs == 1:
        return _replay_part(bag, progress, keep_frames, (0, 1), params, window_s, recorder)
    # spawn: a clean interpreter per worker (no state forked from the caller).
    context = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(jobs - 1, mp_context=context) as pool:
        others = [
            pool.submit(_replay_part, bag, None, keep_frames, (k, jobs), params, window_s)
            for k in range(1, jobs)
        ]
        result, contents = _replay_part(
            bag, progress, keep_frames, (0, jobs), params, window_s, recorder
        )
        parts = [f.result() for f in others]
    order = result.info.channel_names
    channels = dict(result.channels)
    frames, band_frames = list(result.frames), list(result.band_frames)
    for other, _ in parts:
        channels.update(other.channels)
        frames.extend(other.frames)
        band_frames.extend(other.band_frames)
        for k, per_channel in other.windows.items():
            result.windows.setdefault(k, {}).update(per_channel)
    result.windows = {k: result.windows[k] for k in sorted(result.windows)}
    result.channels = {n: channels[n] for n in order if n in channels}
    # Frames in stream order, channels in daq/info order within a frame start.
    result.frames = sorted(frames, key=lambda f: (f[1], order.index(f[0])))
    result.band_frames = sorted(band_frames, key=lambda f: (f[1], order.index(f[0])))
    return result, contents


def _first_info(bag: Path) -> StreamInfo | None:
    """Return the first usable ``daq/info`` of a bag (reads until it is found)."""
    store = typestore()
    for msg in read_messages(bag, contents=BagContents(), topics=(INFO_TOPIC,)):
        try:
            return StreamInfo.from_json(deserialize(msg, store).data)
        except (SignalError, BagError):
            continue
    return None
