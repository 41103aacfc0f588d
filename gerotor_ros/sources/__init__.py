"""Real DAQ sources on the ``daq/frames`` contract: lab files and hardware back ends.

Every source implements one interface, :class:`Source`: ``info`` (its ``daq/info``),
``start()``, ``blocks()`` (calibrated blocks until the file ends or the device is closed),
``close()`` and the context manager. The file readers (:func:`open_file`: WAV/FLAC, TDMS,
CSV, MATLAB), the NI-DAQmx back end and the sound-card back end are opened through their
own libraries; a missing library, driver or device is a :class:`SourceError` that names what
is missing and how to install it.

This package builds on :mod:`gerotor_ros.core` and loads no ROS module; the core does not
import it.
"""

from __future__ import annotations

from gerotor_ros.sources.base import FloatArray, Source, SourceBase
from gerotor_ros.sources.channels import ChannelSpec, parse_channel_map, stream_info
from gerotor_ros.sources.errors import SourceError
from gerotor_ros.sources.files import (
    FILE_KINDS,
    CsvSource,
    FileSource,
    MatSource,
    SoundFileSource,
    TdmsSource,
    open_file,
)
from gerotor_ros.sources.ni_daqmx import NidaqmxSource, nidaqmx_encoder_plan, nidaqmx_plan
from gerotor_ros.sources.soundcard import SoundCardSource

__all__ = [
    'FILE_KINDS',
    'ChannelSpec',
    'CsvSource',
    'FileSource',
    'FloatArray',
    'MatSource',
    'NidaqmxSource',
    'SoundCardSource',
    'SoundFileSource',
    'Source',
    'SourceBase',
    'SourceError',
    'TdmsSource',
    'nidaqmx_encoder_plan',
    'nidaqmx_plan',
    'open_file',
    'parse_channel_map',
    'stream_info',
]
