"""Simulated rig runs through the monitoring pipeline, without ROS (for the study checklist).

A rig run is what ``gerotor up SCENARIO`` would record at one speed, analysed by the same
:class:`~gerotor_ros.core.monitoring.pipeline.MonitoringPipeline` the replay uses; the model's
ground truth (input-shaft speed) is kept beside it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gerotor_ros.core.diagnosis.features import FeatureRecorder
from gerotor_ros.core.diagnosis.grid import record_rig
from gerotor_ros.core.monitoring.config import MonitoringParams
from gerotor_ros.core.monitoring.pipeline import MonitoringPipeline, PipelineResult
from gerotor_ros.core.params import load_params_file
from gerotor_ros.core.rig.config import SIM_RIG_SPECS
from gerotor_ros.core.rig.simulated import build_rig
from gerotor_ros.paths import scenario_file

FloatArray = NDArray[np.float64]


@dataclass
class RigRun:
    """One constant-speed rig run: pipeline result, the raw channels and the true speed.

    Attributes
    ----------
    result : PipelineResult
        What the monitors computed (band levels, dBA, TSA per shaft, spectra).
    samples : dict of str to ndarray
        The DAQ channels after ``settle_s`` (unit of each channel).
    omega1_rad_s : ndarray
        True input-shaft speed at the DAQ instants after ``settle_s`` (rad/s).
    fs : float
        DAQ sample rate (Hz).
    """

    result: PipelineResult
    samples: dict[str, FloatArray]
    omega1_rad_s: FloatArray
    fs: float


def scenario_values(scenario: str | Path, **overrides: Any) -> dict[str, Any]:
    """Return validated ``sim_rig`` parameters of a scenario (name or file) with overrides.

    Override names as in the parameter file, model ones with their prefix:
    ``scenario_values('study_rig', input_speed_rpm=900.0, **{'model.ste_scale': 1.0})``.
    """
    values = load_params_file(scenario_file(str(scenario)), 'sim_rig')
    values.update(overrides)
    return SIM_RIG_SPECS.validate(values)


def run_rig(
    values: dict[str, Any],
    seconds: float,
    settle_s: float = 0.5,
    params: MonitoringParams | None = None,
) -> RigRun:
    """Simulate ``seconds`` of the rig described by validated ``sim_rig`` ``values``.

    The first ``settle_s`` (start-up transient from static equilibrium) go neither into the
    pipeline nor into ``samples``.
    """
    rig = build_rig(values)
    info = rig.stream_info()
    fs = info.sample_rate_hz
    pipe = MonitoringPipeline(params)
    pipe.add_info(info)
    names = info.channel_names
    settle_blocks = int(round(settle_s * fs / rig.block_size))
    blocks = settle_blocks + max(1, int(round(seconds * fs / rig.block_size)))
    kept: list[FloatArray] = []
    omega: list[FloatArray] = []
    for k in range(blocks):
        stamp_ns = round(rig.next_index * 1e9 / fs)
        block = rig.next_block()
        if k < settle_blocks:
            continue
        pipe.add_block(stamp_ns, names, block.samples.astype(np.float32))
        kept.append(block.samples)
        omega.append(block.truth['omega1_rad_s'])
    data = np.concatenate(kept)
    return RigRun(
        pipe.finish(),
        {name: data[:, i] for i, name in enumerate(names)},
        np.concatenate(omega),
        fs,
    )


def diagnosis_recording(
    values: dict[str, Any],
    seconds: float,
    settle_s: float = 0.5,
    encoder_rate_hz: float | None = None,
    encoder: bool = True,
) -> FeatureRecorder:
    """Record a rig run the way the diagnosis reads a bag: DAQ blocks and encoder readings.

    ``values`` are validated ``sim_rig`` parameters; encoder readings come at
    ``encoder_rate_hz`` (default: the scenario's ``encoder_rate_hz``), quantised to the
    encoder's lines and stamped on the DAQ clock, as the ``sim_rig`` node publishes them;
    ``encoder=False`` records none (a rig with a tach only).
    """
    rig = build_rig(values)
    rate = encoder_rate_hz if encoder_rate_hz is not None else values['encoder_rate_hz']
    step = max(1, round(rig.sensors.sample_rate_hz / rate)) if encoder else 0
    recorder, _ = record_rig(rig, seconds, settle_s, step)
    return recorder
