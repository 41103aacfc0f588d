"""Fill numba's cache for every compiled kernel: ``python -m gerotor_ros.warmup``.

``scripts/bootstrap`` runs it once on a fresh clone, so that no node compiles while a stream
runs and no first run waits for LLVM: the monitoring chain (see
:mod:`gerotor_ros.core.monitoring.warmup`) and the simulated rig's dynamic model (about 10 s
to compile on its own).
"""

from __future__ import annotations

import time


def warm_up_rig() -> float:
    """Simulate a few blocks of the rig (compiles the model's kernels); return the seconds."""
    from gerotor_ros.core.model.params import ModelParams
    from gerotor_ros.core.model.profile import SpeedProfile
    from gerotor_ros.core.rig.sensors import SensorParams
    from gerotor_ros.core.rig.simulated import SimulatedRig

    start = time.perf_counter()
    rig = SimulatedRig(
        ModelParams.from_mapping(), SensorParams(), SpeedProfile(700.0),
        ['accel_x', 'accel_y', 'mic', 'tach'], 1024, 0,
    )  # fmt: skip
    for _ in range(3):
        rig.next_block()
    return time.perf_counter() - start


def main() -> None:
    """Compile (or load) every kernel and say how long it took."""
    from gerotor_ros.core.monitoring.warmup import warm_up

    print(f'monitoring kernels ready in {warm_up():.1f} s, model in {warm_up_rig():.1f} s')


if __name__ == '__main__':
    main()
