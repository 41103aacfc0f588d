"""A second, deliberately simple pump-vibration generator: labelled contract bags.

Independent of ``sim_rig`` (no dynamic model, no project code): a housing accelerometer is a
sum of

- mesh harmonics (a few m/s^2) and shaft tones, locked to the shaft angle;
- a structural floor: Gaussian noise band-passed to 3.2-8 kHz (about 0.8 m/s^2 RMS) plus a
  weak broadband floor;
- cavitation: bubble-collapse bursts, at most one per pump-chamber passage, with random
  timing (+-30 % of a passage), random amplitude and a random 3.2-8 kHz carrier, growing
  after the onset (band RMS about 0.8 -> 3 m/s^2);
- backlash impacts: repeatable ringing of two housing modes, once per torque-fluctuation
  cycle (every chamber passage) at a fixed phase, plus mesh sidebands at the chamber
  frequency;
- sensor faults: a flat line (cable off), clipping at a fraction of the peak, or spikes
  (single samples of 5-20 times the RMS, about 30 per second: interference, a loose
  connector).

Everything is scaled by a sensor gain. A tach (once per input revolution) is recorded, and
``daq/info`` carries ``gear_teeth`` and ``rotor_lobes``. Bags are written with rosbags only.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import signal as sps

T0_NS = 1_750_000_000 * 10**9

CLASSES = ('healthy', 'cavitation', 'backlash', 'both', 'flat', 'clipped', 'spikes')

EXPECTED = {
    'healthy': set(),
    'cavitation': {'gerotor/cavitation'},
    'backlash': {'gerotor/backlash_impact'},
    'both': {'gerotor/cavitation', 'gerotor/backlash_impact'},
    'flat': {'gerotor/sensor/accel_x'},
    'clipped': {'gerotor/sensor/accel_x'},
    'spikes': {'gerotor/sensor/accel_x'},
}
"""Alerts that must rise in each class (and no other)."""


@dataclass(frozen=True)
class Case:
    """One labelled recording.

    ``rpm`` is the input speed at the start, ``end_rpm`` at the end (a linear ramp when they
    differ, or with ``step_s`` a step: the speed changes within 0.3 s from ``step_s`` on);
    the fault starts at ``onset_s``.
    """

    label: str
    rpm: float
    end_rpm: float | None = None
    seconds: float = 8.0
    onset_s: float = 3.0
    gain: float = 1.0
    seed: int = 0
    fs: float = 51200.0
    block: int = 1024
    teeth: tuple[int, int, int] = (36, 31, 24)
    lobes: int = 4
    extra: dict[str, float] = field(default_factory=dict)
    step_s: float | None = None
    t0_ns: int = T0_NS
    """Stamp of the first sample (fleets of bags recorded one after another)."""

    @property
    def name(self) -> str:
        change = '-step-' if self.step_s is not None else '-'
        speed = f'{self.rpm:.0f}' + (f'{change}{self.end_rpm:.0f}' if self.end_rpm else '')
        return f'{self.label}_{speed}rpm_g{self.gain:g}_s{self.seed}'

    @property
    def expected(self) -> set[str]:
        return EXPECTED[self.label]


def _band_noise(rng: np.random.Generator, n: int, fs: float, lo: float, hi: float) -> np.ndarray:
    sos = sps.butter(4, [lo, hi], btype='bandpass', fs=fs, output='sos')
    x = sps.sosfilt(sos, rng.standard_normal(n + 2048))[2048:]
    return x / np.std(x)


def _ring(fs: float, modes: tuple[tuple[float, float, float], ...], seconds: float = 0.01):
    """Impulse response of damped housing modes (frequency Hz, damping ratio, weight)."""
    t = np.arange(int(seconds * fs)) / fs
    out = np.zeros_like(t)
    for f, zeta, weight in modes:
        out += weight * np.exp(-zeta * 2 * np.pi * f * t) * np.sin(2 * np.pi * f * t)
    return out


def generate(case: Case) -> tuple[list[str], np.ndarray]:
    """Return channel names and samples (n, 2) float32 of ``accel_x`` and ``tach``."""
    rng = np.random.default_rng(case.seed)
    fs = case.fs
    n = int(case.seconds * fs) // case.block * case.block
    t = np.arange(n) / fs
    end = case.end_rpm if case.end_rpm else case.rpm
    if case.step_s is not None:
        rpm = case.rpm + (end - case.rpm) * np.clip((t - case.step_s) / 0.3, 0.0, 1.0)
    else:
        rpm = case.rpm + (end - case.rpm) * t / case.seconds
    theta = 2 * np.pi * np.cumsum(rpm / 60) / fs  # input-shaft angle (rad)
    z1, _z2, z3 = case.teeth
    out_theta = theta * z1 / z3
    chamber = out_theta * case.lobes / (2 * np.pi)  # chamber passages (cycles)
    after = t >= case.onset_s
    label = case.label
    # Mesh harmonics with random fixed phases, shaft tones.
    speed_factor = (rpm / 1500.0) ** 1.5
    phases = rng.uniform(0, 2 * np.pi, 6)
    mesh = np.zeros(n)
    side = 0.0
    if label in ('backlash', 'both'):
        # Loss of contact once per torque cycle modulates the mesh: sidebands at f_p.
        side = 0.35
    modulation = 1 + side * after * np.cos(2 * np.pi * chamber)
    for k, amp in enumerate((3.0, 1.6, 0.9, 0.5), start=1):
        mesh += amp * speed_factor * np.cos(k * z1 * theta + phases[k]) * modulation
    shafts = 0.4 * np.cos(theta + phases[0]) + 0.25 * np.cos(out_theta + phases[5])
    floor = 0.8 * _band_noise(rng, n, fs, 3200.0, min(8000.0, 0.45 * fs))
    floor += 0.15 * rng.standard_normal(n)
    x = mesh + shafts + floor
    ring = _ring(fs, ((4100.0, 0.02, 1.0), (6300.0, 0.015, 0.7)))
    if label in ('cavitation', 'both'):
        # Bursts: growth over 1.5 s after the onset to a band RMS of about 3 m/s^2.
        cav = np.zeros(n + 4096)
        passages = np.arange(int(np.ceil(chamber[after][0])), int(chamber[-1]))
        times = np.interp(passages, chamber, t)
        burst_len = int(0.0015 * fs)
        window = np.hanning(burst_len)
        carrier_taps = sps.firwin(63, [3300.0, min(7800.0, 0.44 * fs)], pass_zero=False, fs=fs)
        period = np.diff(np.interp(passages, chamber, t), append=times[-1] + 0.005)
        for k, t_k in enumerate(times):
            if rng.random() > 0.75:
                continue  # not every passage collapses bubbles
            jitter = rng.uniform(-0.3, 0.3) * period[k]
            start = int((t_k + jitter) * fs)
            if start < 0 or start + burst_len >= n:
                continue
            grow = min(1.0, (t_k - case.onset_s) / 1.5)
            amp = grow * rng.lognormal(0.0, 0.5)
            carrier = np.convolve(rng.standard_normal(burst_len + 62), carrier_taps, 'valid')
            cav[start : start + burst_len] += amp * window * carrier
        level = (
            np.std(cav[:n][t >= case.onset_s + 1.5]) if case.seconds > case.onset_s + 1.6 else 1.0
        )
        x += cav[:n] * (2.85 / max(level, 1e-12))
    if label in ('backlash', 'both'):
        imp = np.zeros(n + ring.size)
        passages = np.arange(int(np.ceil(chamber[after][0])), int(chamber[-1]))
        times = np.interp(passages + 0.2, chamber, t)  # a fixed phase of every cycle
        for t_k in times:
            start = int(round(t_k * fs))
            if start + ring.size < imp.size:
                imp[start : start + ring.size] += rng.normal(1.0, 0.05) * ring
        x += imp[:n] * 9.0 * speed_factor**0.5
    x *= case.gain
    if label == 'flat':
        x[after] = x[after][0]  # cable off: the last value stays
    elif label == 'clipped':
        limit = 0.3 * np.max(np.abs(x))
        x[after] = np.clip(x[after], -limit, limit)
    elif label == 'spikes':
        at = np.flatnonzero(after & (rng.random(n) < 30.0 / fs))
        rms = np.sqrt(np.mean(x**2))
        x[at] += rng.choice([-1.0, 1.0], at.size) * rng.uniform(5.0, 20.0, at.size) * rms
    tach = np.where(np.mod(theta / (2 * np.pi), 1.0) < 0.04, 5.0, 0.0)
    return ['accel_x', 'tach'], np.column_stack([x, tach]).astype('<f4')


def write_case(
    case: Case, path: Path, tach: bool = True, empty_encoder_topic: bool = False
) -> Path:
    """Write ``case`` as a contract bag (daq/info + daq/frames) at ``path``; return it.

    ``tach=False`` leaves the tach channel out; ``empty_encoder_topic`` adds an
    ``encoder/joint_states`` connection that carries no message (a recorder subscribed to an
    encoder that never published).
    """
    from bagtools import write_stream_bag

    names, samples = generate(case)
    channels = [{'name': 'accel_x', 'unit': 'm/s^2'}, {'name': 'tach', 'unit': 'V'}]
    if not tach:
        names, samples, channels = names[:1], samples[:, :1], channels[:1]
    info = {
        'sample_rate_hz': case.fs,
        'block_size': case.block,
        'source': 'file',
        'channels': channels,
        'gear_teeth': list(case.teeth),
        'rotor_lobes': case.lobes,
    }
    blocks = (
        (
            case.t0_ns + round(k * case.block * 1e9 / case.fs),
            samples[k * case.block : (k + 1) * case.block],
        )
        for k in range(samples.shape[0] // case.block)
    )
    step = 100 if empty_encoder_topic else 0  # the connection, and no reading (no angles)
    return write_stream_bag(path, json.dumps(info), names, blocks, case.t0_ns, step)


def corpus(quick: bool = False) -> list[Case]:
    """Return the evaluation cases: every class at constant speeds and on ramps, gains, seeds.

    ``quick`` keeps a cross-section of about a third (for the tests' time budget).
    """
    cases: list[Case] = []
    speeds = (700.0, 1500.0, 2200.0, 3000.0)
    gains = (0.01, 1.0, 100.0)
    seed = 0
    for label in CLASSES:
        for rpm in speeds:
            if label in ('cavitation', 'both') and rpm < 1500.0:
                continue  # cavitation needs speed: the rule is gated below 1500 rpm
            for gain in gains:
                seed += 1
                cases.append(Case(label, rpm, gain=gain, seed=seed))
    # Speed changes: healthy run-up, run-down, and faults on a ramp.
    cases += [
        Case('healthy', 700.0, 3000.0, seconds=10.0, seed=101),
        Case('healthy', 3000.0, 700.0, seconds=10.0, seed=102, gain=0.1),
        Case('healthy', 1200.0, 2400.0, seconds=6.0, seed=103, gain=30.0),
        Case('healthy', 1500.0, 2500.0, step_s=4.0, seed=109),
        Case('healthy', 2800.0, 1200.0, step_s=4.0, seed=110, gain=3.0),
        Case('cavitation', 1800.0, 2800.0, seconds=8.0, seed=104),
        Case('backlash', 900.0, 1300.0, seconds=8.0, seed=105, gain=5.0),
        # Other gear trains and sample rates.
        Case('healthy', 2000.0, seed=106, teeth=(29, 35, 22), lobes=5, fs=25600.0),
        Case('cavitation', 2000.0, seed=107, teeth=(29, 35, 22), lobes=5, fs=25600.0),
        Case('backlash', 1000.0, seed=108, teeth=(29, 35, 22), lobes=5),
    ]
    if quick:
        cases = cases[::3]
    return cases


def judge(case: Case, alerts: list[dict]) -> tuple[bool, dict[str, float], str]:
    """Judge the replay alerts of a case by the rule of the evaluation.

    Right when every expected alert starts no earlier than 0.5 s before the fault's onset
    and no later than 3 s after it, and no other alert rises at any time. Returns (right,
    delay of each expected alert in s, what was wrong).
    """
    first: dict[str, float] = {}
    for a in alerts:
        if a['level'] in ('WARN', 'ERROR'):
            first.setdefault(a['name'], a['start_s'])
    wrong = []
    delays = {}
    for name in sorted(case.expected):
        if name not in first:
            wrong.append(f'{name} missing')
            continue
        delay = first[name] - case.onset_s
        delays[name] = delay
        if not -0.5 <= delay <= 3.0:
            wrong.append(f'{name} at {first[name]:.2f} s (delay {delay:+.2f} s)')
    for name in sorted(set(first) - case.expected):
        wrong.append(f'false {name} at {first[name]:.2f} s')
    return not wrong, delays, '; '.join(wrong)
