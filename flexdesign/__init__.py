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


_API = ("analyze", "rom", "simulate", "study")  # the CLI's verbs as functions (flexdesign.api), imported on first use


def __getattr__(name):
    # lazy: ``import flexdesign`` stays light (and sets the environment above before numpy loads)
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'flexdesign' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
