"""Parameters of the idle-gear-set model: one spec per parameter (docs/model.md, "Parameter set")."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.params import ParamSet, ParamSpec

MODEL_SPECS = ParamSet(
    [
        ParamSpec('teeth_input', 36, '', 'Teeth of the input gear (gear 1, motor/encoder shaft)', 6, 400),
        ParamSpec('teeth_idler', 31, '', 'Teeth of the idle gear (gear 2)', 6, 400),
        ParamSpec('teeth_output', 24, '', 'Teeth of the output gear (gear 3, pump shaft)', 6, 400),
        ParamSpec('rotor_lobes', 4, '', 'Lobes of the gerotor inner rotor (chamber events per pump rev)', 1, 20),
        ParamSpec('module_m', 2e-3, 'm', 'Gear module', 1e-4, 0.05),
        ParamSpec('pressure_angle_deg', 20.0, 'deg', 'Standard pressure angle', 10.0, 30.0),
        ParamSpec('face_width_m', 12e-3, 'm', 'Face width of all three gears', 1e-3, 0.5),
        ParamSpec('bore_input_m', 20e-3, 'm', 'Bore of the input gear', 1e-3, 1.0),
        ParamSpec('bore_idler_m', 16e-3, 'm', 'Bore of the idle gear', 1e-3, 1.0),
        ParamSpec('bore_output_m', 15e-3, 'm', 'Bore of the output gear', 1e-3, 1.0),
        ParamSpec('young_modulus_pa', 206e9, 'Pa', 'Young modulus of the gear steel', 1e9, 1e12),
        ParamSpec('poisson_ratio', 0.3, '', 'Poisson ratio of the gear steel', 0.0, 0.49),
        ParamSpec('density_kg_m3', 7850.0, 'kg/m^3', 'Density of the gear steel', 100.0, 30000.0),
        ParamSpec('motor_inertia_kg_m2', 5.5e-3, 'kg m^2', 'Motor rotor + coupling + encoder hub', 1e-7, 10.0),
        ParamSpec('pump_inertia_kg_m2', 8.0e-5, 'kg m^2', 'Gerotor rotor set reflected to the pump shaft', 1e-8, 1.0),
        ParamSpec('input_shaft_stiffness_nm_rad', 1.04e4, 'N m/rad', 'Torsional stiffness motor - input gear', 1.0, 1e9),
        ParamSpec('coupling_stiffness_nm_rad', 3.5e3, 'N m/rad', 'Flexible motor coupling, in series with the input shaft (1e12 = rigid)', 1.0, 1e12),
        ParamSpec('pump_shaft_stiffness_nm_rad', 5.97e3, 'N m/rad', 'Torsional stiffness output gear - rotor', 1.0, 1e9),
        ParamSpec('damping_ratio_mesh12', 0.07, '', 'Damping ratio of mesh 1-2', 0.0, 0.99),
        ParamSpec('damping_ratio_mesh23', 0.07, '', 'Damping ratio of mesh 2-3', 0.0, 0.99),
        ParamSpec('damping_ratio_input_shaft', 0.07, '', 'Damping ratio of the input shaft', 0.0, 0.99),
        ParamSpec('damping_ratio_pump_shaft', 0.07, '', 'Damping ratio of the pump shaft', 0.0, 0.99),
        ParamSpec('half_backlash_12_m', 0.25e-3, 'm', 'Half normal backlash of mesh 1-2', 0.0, 2e-3),
        ParamSpec('half_backlash_23_m', 0.25e-3, 'm', 'Half normal backlash of mesh 2-3', 0.0, 2e-3),
        ParamSpec('gated_damping', False, '', 'Mesh damping only while the teeth are in contact'),
        ParamSpec(
            'stiffness_model', 'fourier', '', 'Mesh stiffness: PE Fourier series, PE table or rectangular',
            choices=('fourier', 'table', 'rectangular'),
        ),
        ParamSpec('stiffness_harmonics', 10, '', 'Fourier terms of the mesh stiffness', 0, 200),
        ParamSpec('lanczos_sigma', False, '', 'Apply Lanczos sigma factors to the stiffness series'),
        ParamSpec('accuracy_grade', 7, '', 'ISO 1328-1 accuracy grade of all gears', 0, 12),
        ParamSpec('ste_scale', 1.0, '', 'Actual tooth-to-tooth error / ISO tolerance (rho_a)', 0.0, 5.0),
        ParamSpec('ste_weights', [1.0, 0.4, 0.2], '', 'Relative amplitudes of STE mesh harmonics 1, 2, 3...', 0.0, 10.0),
        ParamSpec('eccentricity_scale', 0.0, '', 'Runout of each gear as a fraction of F_p/2 (0 = none)', 0.0, 5.0),
        ParamSpec('runout_um', [0.0, 0.0, 0.0], 'um', 'Runout (eccentricity on the LOA) of input, idle and output gear, added to eccentricity_scale', 0.0, 500.0),
        ParamSpec('ste_modulation_depth', [0.0, 0.0, 0.0], '', 'Once-per-rev amplitude modulation depth of the tooth-to-tooth STE by input, idle and output gear', 0.0, 1.0),
        ParamSpec('ste_modulation_width_teeth', 0.0, 'teeth', 'Width (FWHM) of a local error zone of the modulation; 0 = sinusoidal over the revolution', 0.0, 12.0),
        ParamSpec('mesh_phase_offset', 0.37, 'cycles', 'Phase gamma of mesh 2-3 relative to mesh 1-2', 0.0, 1.0),
        ParamSpec('drag_torque_nm', 3.0, 'N m', 'Mean pump drag torque', 0.0, 1000.0),
        ParamSpec('fluctuation_factor', 0.0, '', 'Dynamic fluctuation factor lambda of the drag torque', 0.0, 20.0),
        ParamSpec(
            'lambda_definition', 'pp_over_mean', '', 'lambda = peak-to-peak/mean or amplitude/mean',
            choices=('pp_over_mean', 'amp_over_mean'),
        ),
        ParamSpec(
            'drag_waveform', 'sine', '', 'Shape g of the drag fluctuation per chamber passage',
            choices=('sine', 'harmonic5'),
        ),
        ParamSpec('cavitation_onset_rpm', 0.0, 'rpm', 'Input speed above which lambda grows (0 = off)', 0.0, 1e5),
        ParamSpec('cavitation_scale_rpm', 400.0, 'rpm', 'e-folding speed of lambda above the onset', 1.0, 1e5),
        ParamSpec('drive_mode', 'kinematic', '', 'Prescribed motor angle or motor with a torque-speed law',
                  choices=('kinematic', 'motor')),
        ParamSpec('motor_slope_nm_s_rad', 3.0, 'N m s/rad', 'Slip-line slope of the motor (motor mode)', 1e-3, 1e4),
    ]
)  # fmt: skip


@dataclass(frozen=True)
class ModelParams:
    """Validated model parameters (names, units and ranges: :data:`MODEL_SPECS`)."""

    teeth_input: int
    teeth_idler: int
    teeth_output: int
    rotor_lobes: int
    module_m: float
    pressure_angle_deg: float
    face_width_m: float
    bore_input_m: float
    bore_idler_m: float
    bore_output_m: float
    young_modulus_pa: float
    poisson_ratio: float
    density_kg_m3: float
    motor_inertia_kg_m2: float
    pump_inertia_kg_m2: float
    input_shaft_stiffness_nm_rad: float
    coupling_stiffness_nm_rad: float
    pump_shaft_stiffness_nm_rad: float
    damping_ratio_mesh12: float
    damping_ratio_mesh23: float
    damping_ratio_input_shaft: float
    damping_ratio_pump_shaft: float
    half_backlash_12_m: float
    half_backlash_23_m: float
    gated_damping: bool
    stiffness_model: str
    stiffness_harmonics: int
    lanczos_sigma: bool
    accuracy_grade: int
    ste_scale: float
    ste_weights: list[float]
    eccentricity_scale: float
    runout_um: list[float]
    ste_modulation_depth: list[float]
    ste_modulation_width_teeth: float
    mesh_phase_offset: float
    drag_torque_nm: float
    fluctuation_factor: float
    lambda_definition: str
    drag_waveform: str
    cavitation_onset_rpm: float
    cavitation_scale_rpm: float
    drive_mode: str
    motor_slope_nm_s_rad: float

    @classmethod
    def from_mapping(
        cls, values: Mapping[str, Any] | None = None, **overrides: Any
    ) -> ModelParams:
        """Return defaults updated with ``values`` and ``overrides``, validated.

        Raises
        ------
        ParameterError
            For an unknown name, a wrong type or a value out of range.
        """
        merged = dict(values or {})
        merged.update(overrides)
        checked = MODEL_SPECS.validate(merged)
        if not checked['ste_weights']:
            raise ParameterError("parameter 'ste_weights' needs at least one harmonic weight")
        for name in ('runout_um', 'ste_modulation_depth'):
            if len(checked[name]) != 3:
                raise ParameterError(
                    f'parameter {name!r} needs 3 values (input, idle, output gear), '
                    f'got {len(checked[name])}'
                )
        return cls(**checked)

    def replace(self, **changes: Any) -> ModelParams:
        """Return a validated copy with ``changes`` applied."""
        return ModelParams.from_mapping(self.as_dict(), **changes)

    def as_dict(self) -> dict[str, Any]:
        """Return the parameters as a plain dict (JSON-ready)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def input_drive_stiffness_nm_rad(self) -> float:
        """Return the motor-to-input-gear stiffness: coupling and shaft in series (N m/rad)."""
        k_s, k_c = self.input_shaft_stiffness_nm_rad, self.coupling_stiffness_nm_rad
        return k_s * k_c / (k_s + k_c)

    @property
    def pressure_angle_rad(self) -> float:
        """Return the pressure angle in rad."""
        return math.radians(self.pressure_angle_deg)
