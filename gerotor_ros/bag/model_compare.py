"""The operating point of a replayed stream and the model run at the same point."""

from __future__ import annotations

from typing import Any

import numpy as np

from gerotor_ros.core.model.params import ModelParams
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.core.monitoring.pipeline import PipelineResult, run_stream
from gerotor_ros.core.rig.sensors import DAQ_RATES_HZ, SensorParams
from gerotor_ros.core.rig.simulated import SimulatedRig
from gerotor_ros.core.stream import StreamInfo

CONSTANT_SPEED_SPREAD = 0.02
"""A profile whose 5-95 % speed spread is below this fraction of the median is constant."""

PROFILE_POINTS = 200
"""Speed-profile points kept in the report at most."""


def operating_point(result: PipelineResult) -> dict[str, Any]:
    """Return the estimated operating point: median speed and the speed profile (rpm).

    Without any measured speed the speeds are None and the profile ``unknown`` (the reason
    is among the result's problems).
    """
    if not result.speeds:
        return {
            'input_speed_rpm': None,
            'min_speed_rpm': None,
            'max_speed_rpm': None,
            'profile': 'unknown',
            'speed_profile': [],
        }
    t = np.array([s[0] for s in result.speeds])
    rpm = np.array([s[1] for s in result.speeds])
    spread = float((np.percentile(rpm, 95) - np.percentile(rpm, 5)) / np.median(rpm))
    step = max(1, len(t) // PROFILE_POINTS)
    return {
        'input_speed_rpm': float(np.median(rpm)),
        'min_speed_rpm': float(rpm.min()),
        'max_speed_rpm': float(rpm.max()),
        'profile': 'constant' if spread < CONSTANT_SPEED_SPREAD else 'varying',
        'speed_profile': [
            {'t_s': float(a), 'rpm': float(b)} for a, b in zip(t[::step], rpm[::step])
        ],
    }


FOLLOW_MAX_S = 60.0
"""Longest stretch of a varying speed profile the model follows (s of the bag)."""

FOLLOW_INTERVAL_S = 0.05
"""Spacing of the measured speed profile handed to the model (s)."""


def followed_profile(
    result: PipelineResult, op: dict[str, Any]
) -> tuple[SpeedProfile, float] | None:
    """Return the bag's measured speed profile for the model and the seconds it spans.

    ``op`` is the result's :func:`operating_point`. None when the speed is constant (within
    :data:`CONSTANT_SPEED_SPREAD`) or unknown: the model then runs at the median speed.
    """
    if op['profile'] != 'varying':
        return None
    t = np.array([s[0] for s in result.speeds])
    rpm = np.array([s[1] for s in result.speeds])
    keep = (t - t[0]) <= FOLLOW_MAX_S
    t, rpm = t[keep] - t[0], rpm[keep]
    # Frames are stamped at their start: the bag lasts beyond the last speed, held there.
    return SpeedProfile.tabulated(t, rpm, FOLLOW_INTERVAL_S), min(result.duration_s, FOLLOW_MAX_S)


def simulate(
    info: StreamInfo,
    speed_rpm: float,
    seconds: float,
    params: MonitoringParams | None = None,
    profile: SpeedProfile | None = None,
) -> PipelineResult:
    """Run the model at ``speed_rpm`` (or along ``profile``) and the monitors' pipeline.

    The model gets the stream's model parameters and channels (plus ``accel_x`` and a tach
    if it lacks them) and the monitors run with the same ``params`` as on the recording.
    """
    model = info.extra.get('model')
    params_model = (
        ModelParams.from_mapping(model) if isinstance(model, dict) else ModelParams.from_mapping()
    )
    fs = info.sample_rate_hz
    rate = fs if fs in DAQ_RATES_HZ else 51200.0
    cavitation = bool(info.extra.get('cavitation_enabled', False))
    sensors = SensorParams(sample_rate_hz=rate, cavitation_enabled=cavitation)
    names = [
        n for n in info.channel_names if n in ('accel_x', 'accel_y', 'accel_z', 'mic', 'tach')
    ]
    if 'accel_x' not in names:
        names = ['accel_x', *names]
    if 'tach' not in names:
        names.append('tach')
    rig = SimulatedRig(
        params_model,
        sensors,
        profile if profile is not None else SpeedProfile(speed_rpm),
        names,
        info.block_size,
        seed=1,
    )
    sim_info = rig.stream_info()
    blocks = (
        (round(rig.next_index * 1e9 / rate), rig.next_block().samples)
        for _ in range(int(seconds * rate / info.block_size))
    )
    return run_stream(sim_info, blocks, params)
