"""Model items of the study checklist against the two uncertain parameters.

The coupling stiffness and the mesh phase gamma between the idler's meshes are not given by
the paper (docs/model.md, "Static transmission error" (mesh phase), 3.3); this scan shows which checklist items each choice passes.
Prints the markdown rows of the sensitivity table in docs/study.md.

    .venv/bin/python bench/study_sensitivity.py        # about 2.5 min on 2 cores
"""

from __future__ import annotations

from gerotor_ros import checklist
from gerotor_ros.core.model.params import ModelParams

GAMMAS = (0.37, 0.39)
COUPLINGS_NM_RAD = (2.5e3, 3e3, 3.5e3, 4e3, 5e3, 1e12)


def main() -> None:
    print('| gamma | coupling (N m/rad) | model items | failing |')
    print('|---|---|---|---|')
    for gamma in GAMMAS:
        for coupling in COUPLINGS_NM_RAD:
            params = ModelParams.from_mapping(
                mesh_phase_offset=gamma, coupling_stiffness_nm_rad=coupling
            )
            measured = checklist.model_measurements(2, params)
            checks = [item(measured) for item in checklist.MODEL_ITEMS]
            failing = [c.id for c in checks if not c.passed]
            name = 'rigid' if coupling > 1e9 else f'{coupling:.3g}'
            passed = len(checks) - len(failing)
            print(
                f'| {gamma:g} | {name} | {passed}/{len(checks)} | {", ".join(failing) or "-"} |',
                flush=True,
            )


if __name__ == '__main__':
    main()
