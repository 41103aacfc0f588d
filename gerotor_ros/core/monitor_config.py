"""Settings of the per-channel monitoring chain.

Kept apart from :mod:`gerotor_ros.core.monitor` so that nodes which only read the settings
(parameter specs, band_rms, detector) do not load the compiled kernels (numba and LLVM
cost ~60-130 MiB of resident memory per process).
"""

from __future__ import annotations

from dataclasses import dataclass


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
