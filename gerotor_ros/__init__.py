"""gerotor_ros: condition monitoring of gerotor pumps driven through an idle gear set."""

import os

# The monitors make many small numpy/BLAS calls per block; OpenBLAS worker threads spin
# between them and doubled the CPU a node uses (measured in bench/bench_signal.py). One
# thread per process unless the user says otherwise; this must run before numpy loads.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

__version__ = '0.1.0'
