"""flexdesign: finite-element design and analysis of flexure-based precision positioning stages."""

import os

# Before numpy loads OpenBLAS: the large solves run in MKL PARDISO on every core, and OpenBLAS's threads,
# spinning after each of ARPACK's small dense products, take a core from PARDISO's substitutions (measured
# at 100 k DOFs: 0.10 s a solve interleaved with them, 0.047 s with OpenBLAS on one thread).  A value the
# user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# in every study point's hash: raise it whenever a figure can change (0.2.0: the node-pair assembly, explicit
# PARDISO settings, puu_limb necks three elements across, healed notch cuts; 0.4.1: no folded plan quads, the notched lever finer at its output;
# 0.5.0: stages from superelements, the declarative input layer)
__version__ = "0.5.0"
