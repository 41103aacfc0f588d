"""gerotor_ros: condition monitoring of gerotor pumps driven through an idle gear set."""

import os

# OpenBLAS worker threads spin between calls; when the monitors still made BLAS calls per
# frame that doubled a node's CPU (bench/bench_signal.py). The chain avoids BLAS now; one
# thread per process stays the default for the rest (it only applies before numpy loads).
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

__version__ = '0.1.0'


def interrupted_while_loading(signum: int, frame: object) -> None:
    """Exit at once with 128 + ``signum``: a node executable's SIGINT handler until it runs.

    Defined here, in the module every node process loads first, so that
    :mod:`gerotor_ros.nodes` can install it before anything else loads;
    :func:`gerotor_ros.ros.node.run_nodes` recognises it and puts Python's handler back.
    """
    os._exit(128 + signum)
