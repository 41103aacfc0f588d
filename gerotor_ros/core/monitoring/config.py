"""Configuration of the monitoring chain: the monitors' parameter specs and what is built from them.

The parameter specs of the three monitors (tsa, band_rms, detector), shared sub-specs (tach
trigger, gear train), the typed settings built from validated values
(:class:`MonitorConfig`, :class:`~gerotor_ros.core.monitoring.alarms.RuleConfig`) and
:class:`MonitoringParams`, the validated parameters of all three monitors as the live nodes
read them. ROS-free: the nodes declare these specs as ROS parameters, the offline replay
validates ``--params-file`` YAML against them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from gerotor_ros.core.monitoring.alarms import RuleConfig
from gerotor_ros.core.params import ParamSet, ParamSpec
from gerotor_ros.core.stream import StreamInfo


@dataclass(frozen=True)
class MonitorConfig:
    """Settings of the monitoring chain.

    Attributes
    ----------
    teeth : tuple of int
        Teeth of the input, idle and output gear.
    rotor_lobes : int
        Lobes of the gerotor inner rotor (on the output shaft).
    samples_per_rev : int
        Angle-domain samples per revolution of each shaft.
    tsa_revs : int
        Revolutions per TSA record.
    tsa_mode : str
        ``block``, ``running`` or ``exponential``.
    min_speed_rpm : float
        Lowest input speed the anti-alias filters are designed for.
    frame_s : float
        Length of the order/envelope analysis frames (s), frames do not overlap.
    mesh_high_hz : float
        Highest frequency of the mesh harmonics summed into rms0 (Hz).
    sidebands : int
        Pump-frequency sidebands each side of a mesh harmonic counted in rms0.
    envelope_band_hz : tuple of float
        Band demodulated for the cavitation envelope indicator (Hz).
    """

    teeth: tuple[int, int, int] = (36, 31, 24)
    rotor_lobes: int = 4
    samples_per_rev: int = 1024
    tsa_revs: int = 16
    tsa_mode: str = 'block'
    min_speed_rpm: float = 600.0
    frame_s: float = 0.32
    mesh_high_hz: float = 10000.0
    sidebands: int = 0
    envelope_band_hz: tuple[float, float] = (3000.0, 8000.0)

    def pump_frequency_hz(self, input_speed_rpm: float) -> float:
        """Return the chamber-passing frequency at an input speed (Hz)."""
        z1, _, z3 = self.teeth
        return self.rotor_lobes * input_speed_rpm / 60 * z1 / z3

    def mesh_frequency_hz(self, input_speed_rpm: float) -> float:
        """Return the mesh frequency z1 n / 60 (Hz)."""
        return self.teeth[0] * input_speed_rpm / 60


TACH_SPECS = [
    ParamSpec('tach_channel', 'tach', '', 'Name of the tach channel in daq/frames'),
    ParamSpec('pulses_per_rev', 1, '', 'Tach pulses per input revolution', 1, 100000),
    ParamSpec('tach_low_v', 1.5, 'V', 'Tach trigger re-arm level', -100.0, 100.0),
    ParamSpec('tach_high_v', 3.5, 'V', 'Tach trigger level', -100.0, 100.0),
]
"""The Schmitt trigger that turns a tach channel into pulse times."""

GEAR_TRAIN_SPECS = [
    ParamSpec(
        'teeth',
        [36, 31, 24],
        '',
        'Teeth of input, idle and output gear (daq/info gear_teeth wins)',
        6,
        400,
    ),
    ParamSpec(
        'rotor_lobes', 4, '', 'Lobes of the gerotor inner rotor (daq/info rotor_lobes wins)', 1, 20
    ),
]
"""The input -> idle -> output gear train and the pump on the output shaft."""


ANGLE_SOURCES = ('auto', 'tach', 'encoder', 'constant', 'tacholess')
"""Where the input-shaft angle can come from (``angle_source``)."""

TSA_SPECS = ParamSet(
    [
        ParamSpec('channels', ['accel_x', 'accel_y', 'mic'], '', 'Channels to monitor (others are ignored)'),
        ParamSpec('angle_source', 'auto', '', 'Input-shaft angle: auto (the tach channel, else encoder/joint_states, else a constant speed_rpm, else tacholess), or one of them', choices=ANGLE_SOURCES),
        ParamSpec('speed_rpm', 0.0, 'rpm', 'Constant input speed of a recording without tach or encoder (0 = unknown)', 0.0, 1e5),
        ParamSpec('tacholess_order', 0.0, '', 'Order (cycles per input revolution) of the line tracked without tach; 0 = the mesh, teeth[0]', 0.0, 1000.0),
        ParamSpec('max_speed_rpm', 6000.0, 'rpm', 'Highest input speed the tacholess search considers', 10.0, 1e5),
        *TACH_SPECS,
        *GEAR_TRAIN_SPECS,
        ParamSpec('samples_per_rev', 1024, '', 'Angle-domain samples per shaft revolution', 64, 16384),
        ParamSpec('tsa_revs', 16, '', 'Revolutions per TSA record (memory in exponential mode)', 1, 100000),
        ParamSpec('tsa_mode', 'block', '', 'TSA form', choices=('block', 'running', 'exponential')),
        ParamSpec('min_speed_rpm', 600.0, 'rpm', 'Lowest input speed the anti-alias filters are designed for', 10.0, 20000.0),
        ParamSpec('frame_s', 0.32, 's', 'Length of the feature frames', 0.01, 60.0),
        ParamSpec('mesh_high_hz', 10000.0, 'Hz', 'Highest frequency of the mesh harmonics summed into rms0', 10.0, 1e6),
        ParamSpec('sidebands', 0, '', 'Pump sidebands each side of a mesh harmonic in rms0', 0, 20),
        ParamSpec('publish_waveforms', True, '', 'Publish TSA waveforms and order spectra'),
    ]
)  # fmt: skip


def monitor_config(values: Mapping[str, Any] | TsaSettings, info: StreamInfo) -> MonitorConfig:
    """Return the MonitorConfig of ``tsa`` parameters (``daq/info`` teeth win)."""
    s = TsaSettings.of(values)
    teeth = info.extra.get('gear_teeth', s.teeth)
    return MonitorConfig(
        teeth=(int(teeth[0]), int(teeth[1]), int(teeth[2])),
        rotor_lobes=int(info.extra.get('rotor_lobes', s.rotor_lobes)),
        samples_per_rev=s.samples_per_rev,
        tsa_revs=s.tsa_revs,
        tsa_mode=s.tsa_mode,
        min_speed_rpm=s.min_speed_rpm,
        frame_s=s.frame_s,
        mesh_high_hz=s.mesh_high_hz,
        sidebands=s.sidebands,
    )


RULES = ('cavitation', 'backlash_impact')
_DEFAULTS: dict[str, dict[str, Any]] = {
    # Bubble collapses are random and never repeat, but follow the pump chambers: the
    # chamber-cycle modulation of the high band's non-repeating energy (docs/nodes.md, "detector").
    'cavitation': dict(
        indicator='hf_cavitation_index',
        unit='',
        alert=0.06,
        danger=0.2,
        min_speed=0.0,
        enter_delay=0.6,
    ),
    # Contact loss and re-entry repeat at the same shaft angle every torque cycle: the
    # chamber-cycle modulation of the high band's repeating energy.
    'backlash_impact': dict(
        indicator='hf_impact_index',
        unit='',
        alert=0.08,
        danger=0.2,
        min_speed=0.0,
        enter_delay=0.6,
    ),
}


def _rule_specs(rule: str) -> list[ParamSpec]:
    d = _DEFAULTS[rule]
    return [
        ParamSpec(f'{rule}.indicator', d['indicator'], '', f'Feature of monitor/<channel> watched by the {rule} rule'),
        ParamSpec(f'{rule}.enabled', True, '', 'The rule judges (false: it stays OK, reported as disabled)', read_only=False),
        ParamSpec(f'{rule}.alert', d['alert'], d['unit'], 'Alert (WARN) threshold', 0.0, 1e9, read_only=False),
        ParamSpec(f'{rule}.danger', d['danger'], d['unit'], 'Danger (ERROR) threshold', 0.0, 1e9, read_only=False),
        ParamSpec(f'{rule}.hysteresis', 0.2, '', 'Fraction below a threshold needed to leave its level', 0.0, 0.95, read_only=False),
        ParamSpec(f'{rule}.enter_delay_s', d['enter_delay'], 's', 'Time a higher level must persist before it is entered', 0.0, 3600.0, read_only=False),
        ParamSpec(f'{rule}.leave_delay_s', 2.0, 's', 'Time a lower level must persist before it is entered', 0.0, 3600.0, read_only=False),
        ParamSpec(f'{rule}.min_speed_rpm', d['min_speed'], 'rpm', 'Rule active from this input speed', 0.0, 1e5, read_only=False),
        ParamSpec(f'{rule}.max_speed_rpm', 100000.0, 'rpm', 'Rule active up to this input speed', 0.0, 1e5, read_only=False),
        ParamSpec(f'{rule}.latch', False, '', 'Alarms stay until acknowledged', read_only=False),
        ParamSpec(f'{rule}.baseline_s', 0.0, 's', 'Learn a per-speed baseline for this long; thresholds become ratios (0 = off)', 0.0, 1e6),
        ParamSpec(f'{rule}.baseline_alert', 2.0, '', 'With baseline_file: alert at this ratio to the healthy level of the speed bin', 0.0, 1e9, read_only=False),
        ParamSpec(f'{rule}.baseline_danger', 4.0, '', 'With baseline_file: danger at this ratio to the healthy level of the speed bin', 0.0, 1e9, read_only=False),
    ]  # fmt: skip


RUN_TIME_RULE_KEYS = (
    'enabled', 'alert', 'danger', 'hysteresis', 'enter_delay_s', 'leave_delay_s',
    'min_speed_rpm', 'max_speed_rpm', 'latch', 'baseline_alert', 'baseline_danger',
)  # fmt: skip
"""Rule settings the detector applies while it runs (``ros2 param set``): the rule's state
(level, delay clocks, baseline) is kept, the next frame is judged with the new settings."""


DETECTOR_SPECS = ParamSet(
    [
        ParamSpec('channel', 'accel_x', '', 'Channel whose features the rules watch'),
        ParamSpec('stale_after_s', 1.0, 's', 'No frames (or features) for this long turns statuses STALE', 0.05, 3600.0),
        ParamSpec('flat_threshold', 1e-6, '', 'Peak-to-peak below which a block is a flat line (channel units)', 0.0, 1e9),
        ParamSpec('clip_level', 1e6, '', 'Absolute value at which a sample counts as clipped (channel units)', 0.0, 1e12),
        ParamSpec('fault_blocks', 3, '', 'Consecutive bad blocks before a sensor fault', 1, 100000),
        ParamSpec('baseline_file', '', '', 'Healthy levels per speed bin from gerotor baseline; empty = absolute thresholds'),
        ParamSpec('flat_ratio', 1e-3, '', "Peak-to-peak below this times the channel's typical one is a flat line", 0.0, 1.0),
        ParamSpec('stuck_fraction', 0.02, '', 'Fraction of samples exactly at the block extremes that means clipping (flat tops)', 0.0, 1.0),
        ParamSpec('spike_blocks', 4, '', 'Blocks with spikes (single samples no band-limited vibration makes) among the last 20 that mean a spiky sensor; 0 = off', 0, 20),
        ParamSpec('max_accel_m_s2', 5e5, 'm/s^2', 'Largest possible housing acceleration; above it the unit or sensitivity is wrong', 1.0, 1e12),
        ParamSpec('max_sound_pa', 2e4, 'Pa', 'Largest possible sound pressure (180 dB); above it the unit or sensitivity is wrong', 1e-3, 1e12),
        *[spec for rule in RULES for spec in _rule_specs(rule)],
    ]
)  # fmt: skip


def rule_config(rule: str, values: dict[str, Any]) -> RuleConfig:
    """Return the RuleConfig of ``rule`` from validated node parameters."""
    v = DETECTOR_SPECS.section(values, rule)
    default = _DEFAULTS[rule]
    return RuleConfig(
        name=f'gerotor/{rule}',
        indicator=v['indicator'],
        unit=str(default['unit']) if v['indicator'] == default['indicator'] else '',
        alert=v['alert'],
        danger=v['danger'],
        hysteresis=v['hysteresis'],
        enter_delay_s=v['enter_delay_s'],
        leave_delay_s=v['leave_delay_s'],
        min_speed_rpm=v['min_speed_rpm'],
        max_speed_rpm=v['max_speed_rpm'],
        latch=v['latch'],
        enabled=v['enabled'],
        baseline_s=v['baseline_s'],
        baseline_alert=v['baseline_alert'],
        baseline_danger=v['baseline_danger'],
    )


BAND_RMS_SPECS = ParamSet(
    [
        ParamSpec('frame_duration_s', 0.16, 's', 'Length of each analysis frame', 1e-3, 60.0),
        ParamSpec('update_period_s', 0.16, 's', 'Time between published values (frame hop)', 1e-3, 60.0),
        ParamSpec('band_split_hz', 3000.0, 'Hz', 'Edge between rms1 (below) and rms2 (above)', 1.0, 1e6),
        ParamSpec('extra_bands_hz', [3000.0, 8000.0], 'Hz', 'Further bands as flat [low, high, ...] pairs, published as band_<low>_<high>', 0.0, 1e6),
        ParamSpec('window', 'hann', '', 'Analysis window', choices=('hann', 'rect')),
        ParamSpec('a_weighted_channels', ['mic'], '', 'Channels (in Pa) that also get the dBA level'),
        ParamSpec('exclude_channels', ['tach'], '', 'Channels not analysed'),
    ]
)  # fmt: skip


def check_detector(values: Mapping[str, Any]) -> None:
    """Run the detector's checks across parameters (each rule's alert below its danger ...).

    Raises
    ------
    ParameterError
        If values valid one by one do not fit together; the message names the rule.
    """
    for rule in RULES:
        rule_config(rule, dict(values))


MONITOR_SPECS: dict[str, ParamSet] = {
    'tsa': TSA_SPECS,
    'band_rms': BAND_RMS_SPECS,
    'detector': DETECTOR_SPECS,
}
"""The monitors whose processing the offline replay repeats, with their specs (in the
order the replay runs them)."""


def _defaults(node: str) -> dict[str, Any]:
    values = MONITOR_SPECS[node].validate({})
    if node == 'detector':
        check_detector(values)
    return values


@dataclass(frozen=True)
class MonitoringParams:
    """The validated parameters of the three monitors, as the live nodes would read them.

    Build from parameter files with :func:`gerotor_ros.specs.monitoring_params`; the
    defaults are every spec's defaults.
    """

    tsa: dict[str, Any] = field(default_factory=lambda: _defaults('tsa'))
    band_rms: dict[str, Any] = field(default_factory=lambda: _defaults('band_rms'))
    detector: dict[str, Any] = field(default_factory=lambda: _defaults('detector'))

    def with_tsa(self, **values: Any) -> MonitoringParams:
        """Return a copy with some tsa parameters changed (validated)."""
        return MonitoringParams(
            TSA_SPECS.validate({**self.tsa, **values}), self.band_rms, self.detector
        )

    def with_detector(self, **values: Any) -> MonitoringParams:
        """Return a copy with some detector parameters changed (validated)."""
        detector = DETECTOR_SPECS.validate({**self.detector, **values})
        check_detector(detector)
        return MonitoringParams(self.tsa, self.band_rms, detector)


# ------------------------------------------------------------- typed settings of a monitor

_S = TypeVar('_S')


def _typed(cls: type[_S], specs: ParamSet, values: Mapping[str, Any] | _S) -> _S:
    """Return ``cls`` built from validated parameter values (lists become tuples)."""
    if isinstance(values, cls):
        return values
    assert isinstance(values, Mapping)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    checked = specs.validate({k: v for k, v in values.items() if k in specs.names()})
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in checked.items() if k in names}
    return cls(**kwargs)


@dataclass(frozen=True)
class TsaSettings:
    """The tsa monitor's parameters, typed (one field per name of :data:`TSA_SPECS`).

    Build with :meth:`of` from validated values; units and meanings are the spec's
    (``gerotor params tsa``).
    """

    channels: tuple[str, ...]
    angle_source: str
    speed_rpm: float
    tacholess_order: float
    max_speed_rpm: float
    tach_channel: str
    pulses_per_rev: int
    tach_low_v: float
    tach_high_v: float
    teeth: tuple[int, ...]
    rotor_lobes: int
    samples_per_rev: int
    tsa_revs: int
    tsa_mode: str
    min_speed_rpm: float
    frame_s: float
    mesh_high_hz: float
    sidebands: int
    publish_waveforms: bool

    @classmethod
    def of(cls, values: Mapping[str, Any] | TsaSettings) -> TsaSettings:
        """Return the settings of ``tsa`` parameter values (validated again)."""
        return _typed(cls, TSA_SPECS, values)


@dataclass(frozen=True)
class BandSettings:
    """The band_rms monitor's parameters, typed (one field per name of :data:`BAND_RMS_SPECS`)."""

    frame_duration_s: float
    update_period_s: float
    band_split_hz: float
    extra_bands_hz: tuple[float, ...]
    window: str
    a_weighted_channels: tuple[str, ...]
    exclude_channels: tuple[str, ...]

    @classmethod
    def of(cls, values: Mapping[str, Any] | BandSettings) -> BandSettings:
        """Return the settings of ``band_rms`` parameter values (validated again)."""
        return _typed(cls, BAND_RMS_SPECS, values)


@dataclass(frozen=True)
class DetectorSettings:
    """The detector's parameters, typed: its own, then one RuleConfig per rule.

    One field per name of :data:`DETECTOR_SPECS` outside the rules' sections; the rules'
    ``<rule>.<key>`` parameters are ``rules[rule]``.
    """

    channel: str
    stale_after_s: float
    flat_threshold: float
    clip_level: float
    fault_blocks: int
    baseline_file: str
    flat_ratio: float
    stuck_fraction: float
    spike_blocks: int
    max_accel_m_s2: float
    max_sound_pa: float
    rules: dict[str, RuleConfig] = field(default_factory=dict)

    @classmethod
    def of(cls, values: Mapping[str, Any] | DetectorSettings) -> DetectorSettings:
        """Return the settings of ``detector`` parameter values (validated and cross-checked)."""
        if isinstance(values, DetectorSettings):
            return values
        checked = DETECTOR_SPECS.validate(dict(values))
        own = {k: v for k, v in checked.items() if '.' not in k}  # the rules' keys have a dot
        return cls(**own, rules={r: rule_config(r, checked) for r in RULES})

    def max_level(self, unit: str) -> float:
        """Return the largest physically possible value of a channel in ``unit``."""
        if unit == 'm/s^2':
            return self.max_accel_m_s2
        if unit == 'Pa':
            return self.max_sound_pa
        return math.inf
