"""bpo_ros: base placement optimisation for coverage mobile manipulation tasks."""

import os

# The planning's linear algebra is many small products, where OpenBLAS threads only fight
# the node's other threads (and other processes) for the cores: measured side by side, a
# (3809 x 239) matrix-vector product took 0.28 ms with one thread and 8 ms with two on a
# loaded 2-core machine, and the whole washbasin plan 15 % more. Set before numpy loads,
# as the nodes' and commands' entry points import bpo_ros first; the user's value wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

__version__ = '0.1.0'
