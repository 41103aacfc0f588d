"""Speed of the model: compiled RK4 vs solve_ivp (DOP853) on the same RHS, and sweep wall time.

Run: ``.venv/bin/python bench/bench_model.py``. Prints simulated seconds per CPU second
(= multiples of real time) at 51.2 kHz output with 4 RK4 substeps per sample.
"""

from __future__ import annotations

import os
import time

from gerotor_ros.core.model.analysis import Protocol, run_sweep
from gerotor_ros.core.model.simulator import Simulator, reference_solution
from gerotor_ros.core.model.profile import SpeedProfile
from gerotor_ros.core.model.params import ModelParams

FS = 51200.0


def compiled(rpm: float, seconds: float = 2.0) -> float:
    sim = Simulator(ModelParams.from_mapping(), SpeedProfile(rpm), FS, 4)
    sim.run(1024)  # compile / load the cache outside the timing
    block = 1024  # the streaming block size of sim_rig
    start = time.process_time()
    for _ in range(int(seconds * FS / block)):
        sim.run(block)
    return seconds / (time.process_time() - start)


def dop853(rpm: float, seconds: float = 0.05) -> float:
    sim = Simulator(ModelParams.from_mapping(), SpeedProfile(rpm), FS, 4)
    sim.run(1024)
    start = time.process_time()
    reference_solution(sim, int(seconds * FS), rtol=1e-9, atol=1e-13)
    return seconds / (time.process_time() - start)


def main() -> None:
    print(f'cores: {os.cpu_count()}')
    for rpm in (700.0, 3000.0):
        fast, ref = compiled(rpm), dop853(rpm)
        print(
            f'{rpm:6.0f} rpm: compiled RK4 {fast:6.1f} x real time, '
            f'solve_ivp DOP853 {ref:7.4f} x real time, ratio {fast / ref:6.0f}'
        )
    for kind in ('speed', 'fluctuation', 'backlash'):
        start = time.monotonic()
        points = run_sweep(kind, ModelParams.from_mapping(), Protocol(), jobs=2)
        print(
            f'{kind} sweep: {len(points)} points, {time.monotonic() - start:.1f} s wall (2 jobs)'
        )


if __name__ == '__main__':
    main()
