"""Discrete time: the exact zero-order-hold update of a linear system over one sample time."""

from __future__ import annotations

import numpy as np


def zoh(A: np.ndarray, B: np.ndarray, dt: float):
    """Exact zero-order-hold discretisation: (Ad, Bd) with x_{k+1} = Ad x_k + Bd u_k."""
    import scipy.linalg as sla

    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A, B
    E = sla.expm(big * dt)
    return E[:n, :n], E[:n, n:]
