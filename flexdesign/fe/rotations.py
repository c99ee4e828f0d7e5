"""Finite rotations of reference points for the large-deflection statics (:mod:`flexdesign.fe.nonlinear`).

A rigid reference (RBE2) whose nodes follow its finite rotation: ``u_s = t + (R(dtheta) R0 - I) d_s`` with
``d_s`` a node's arm in the undeformed state and R the rotation of the reference's rotation vector measured from a
*base* (``theta0``, ``R0``: the identity until the rotation passes 90 degrees, then the last converged state's, so
that the parametrisation never meets its singularity at 360 degrees).  Below 90 degrees the reference's rotation
DOFs are its rotation vector (CalculiX's ``*RIGID BODY`` ROT NODE): a moment on them is exact for a rotation
about a fixed axis, and :func:`moment_axis_error` says how far a 3-D rotation takes it from a dead moment.

An averaging reference (RBE3) reports the finite rigid motion that best fits its nodes (:func:`fitted_motion`:
the weighted Kabsch fit); the loads it spreads are dead nodal forces, exact for forces and a dead couple for a
moment (:func:`couple_error`).

Every function of a rotation vector here takes complex input (no ``abs``, no conjugate), so that the constraint's
second derivative is its gradient's complex-step derivative, exact to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from . import constraints

SMALL = 1e-3  # |theta| below which the coefficients come from their series (rounding-free, complex-safe)
REBASE = 0.5 * np.pi  # a rotation from the base past this re-bases on the converged state


def skew(v) -> np.ndarray:
    """[v]x for one vector (complex allowed)."""
    return np.array([[0 * v[0], -v[2], v[1]], [v[2], 0 * v[0], -v[0]], [-v[1], v[0], 0 * v[0]]])


def _coefficients(theta):
    """sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3 of t = |theta| (via t^2 = theta . theta: complex-safe)."""
    t2 = theta @ theta
    if abs(t2) < SMALL**2:
        return (1 - t2 / 6 + t2**2 / 120, 0.5 - t2 / 24 + t2**2 / 720, 1 / 6 - t2 / 120 + t2**2 / 5040)
    t = np.sqrt(t2)
    return np.sin(t) / t, (1 - np.cos(t)) / t2, (t - np.sin(t)) / (t2 * t)


def matrix(theta) -> np.ndarray:
    """R(theta) by Rodrigues' formula."""
    a, b, _ = _coefficients(theta)
    S = skew(theta)
    return np.eye(3) + a * S + b * (S @ S)


def tangent(theta) -> np.ndarray:
    """T(theta) with R(theta + dtheta) = R(dw) R(theta), dw = T(theta) dtheta: the spatial angular velocity of a
    rotation vector's rate."""
    _, b, c = _coefficients(theta)
    S = skew(theta)
    return np.eye(3) + b * S + c * (S @ S)


def unwrap(rotvec: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The rotation vector of the same rotation nearest ``near`` (a log map's answer is within pi; a rotation that
    has turned further keeps its count of turns)."""
    t = np.linalg.norm(rotvec)
    if t < 1e-12:
        return rotvec
    axis = rotvec / t
    candidates = [rotvec + 2 * np.pi * k * axis for k in range(-3, 4)]
    return min(candidates, key=lambda c: np.linalg.norm(c - near))


def moment_gradient(dtheta, B: np.ndarray) -> np.ndarray:
    """d/d(dtheta) of sum_s f_s . R(dtheta) b_s, with B = sum_s b_s f_s^T: T^T m, m = sum_s (R b_s) x f_s."""
    M = matrix(dtheta) @ B
    m = np.array([M[1, 2] - M[2, 1], M[2, 0] - M[0, 2], M[0, 1] - M[1, 0]])
    return tangent(dtheta).T @ m


def moment_hessian(dtheta, B: np.ndarray) -> np.ndarray:
    """The second derivative of sum_s f_s . R(dtheta) b_s (3 x 3, symmetric): the complex step of its gradient."""
    h = 1e-30
    H = np.empty((3, 3))
    for j in range(3):
        step = np.asarray(dtheta, complex).copy()
        step[j] += 1j * h
        H[:, j] = moment_gradient(step, B).imag / h
    return 0.5 * (H + H.T)


def moment_axis_error(dtheta, moment_dofs: np.ndarray) -> float:
    """How far a generalised moment Q on a rotation vector is from the same dead moment in space: the spatial
    moment it is, T^-T Q, against Q (zero while the rotation stays about Q's axis)."""
    q = np.linalg.norm(moment_dofs)
    if q == 0:
        return 0.0
    spatial = np.linalg.solve(tangent(np.asarray(dtheta, float)).T, moment_dofs)
    return float(np.linalg.norm(spatial - moment_dofs) / q)


def fitted_motion(x0: np.ndarray, u: np.ndarray, weights: np.ndarray, point: np.ndarray):
    """The finite rigid motion that best fits nodes at ``x0`` displaced by ``u`` (weighted least squares, the
    averaging coupling's fit): (translation of ``point``, rotation vector, weighted centroid moved)."""
    w = weights / weights.sum()
    c0 = w @ x0
    c = w @ (x0 + u)
    rotation = Rotation.align_vectors(x0 + u - c, x0 - c0, weights=w)[0]
    moved = c + rotation.apply(point - c0)
    return moved - point, rotation.as_rotvec(), c


def couple_error(x: np.ndarray, forces: np.ndarray, force: np.ndarray, moment: np.ndarray, point: np.ndarray,
                 centre: np.ndarray, span: float) -> float:
    """Dead nodal ``forces`` at deformed positions ``x`` against the load they stand for (``force`` through the
    moved ``point`` and a dead ``moment``), as the moment about the deformed ``centre`` relative to the load's
    size (``span``: the region's radius)."""
    actual = np.cross(x - centre, forces).sum(axis=0)
    meant = moment + np.cross(point - centre, force)
    size = np.linalg.norm(moment) + np.linalg.norm(force) * span
    return float(np.linalg.norm(actual - meant) / size) if size > 0 else 0.0


@dataclass
class Base:
    """Where a rigid reference's rotation is measured from: its rotation DOFs' values and its rotation there."""

    theta: np.ndarray  # (3,) rad, the reference's rotation DOFs (its own axes)
    R: np.ndarray  # (3, 3) the global rotation


@dataclass
class _Rigid:
    ref: object  # constraints.Reference
    rotation_dofs: np.ndarray  # (3,) full DOFs
    slave: np.ndarray  # (n, 3) full DOFs of its nodes
    arms: np.ndarray  # (n, 3) m, undeformed node - reference point
    to_global: np.ndarray  # (3, 3) the reference's axes -> global
    rotation_rows: sp.csr_matrix  # (3, n_free): the global rotation vector per unit q


class FiniteCouplings:
    """A linear DOF map's rigid couplings with finite rotations: the full state ``u(q)``, its Jacobian ``T + D``
    and the constraint's second-derivative stiffness, given the linear state ``v = T q + prescribed``.

    An averaging reference's DOFs stay the linear fit of its nodes in the equations (they carry no stiffness;
    a load on them is spread by the linear weights), and :meth:`fitted` reports their finite motion."""

    def __init__(self, problem):
        dm = problem.dofmap
        self.dofmap, self.points = dm, problem.mesh.points
        self.C = dm.C.tocsr() if dm.C is not None else None
        T = dm.T.tocsr()
        self.rigid, self.averaging = [], []
        for ref in problem.references:
            rd = ref.dofs(dm.n_node_dofs)
            to_global = ref.axes.T if ref.axes is not None else np.eye(3)
            if ref.coupling == "rigid":
                self.rigid.append(_Rigid(ref, rd[3:], 3 * ref.nodes[:, None] + np.arange(3),
                                         self.points[ref.nodes] - ref.position, to_global,
                                         sp.csr_matrix(to_global) @ T[rd[3:]]))
            else:
                self.averaging.append(ref)

    def initial(self) -> list[Base]:
        return [Base(np.zeros(3), np.eye(3)) for _ in self.rigid]

    def rotations(self, v: np.ndarray, bases: list[Base]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per rigid reference: (its rotation vector from the base, global; its global rotation matrix)."""
        out = []
        for item, base in zip(self.rigid, bases):
            dtheta = item.to_global @ (v[item.rotation_dofs] - base.theta)
            out.append((dtheta, matrix(dtheta) @ base.R))
        return out

    def _chain(self, c: np.ndarray) -> np.ndarray:
        """A change of the rigid nodes carried into the averaging references that follow them."""
        return c + self.C @ c if self.C is not None else c

    def state(self, v: np.ndarray, rotations) -> np.ndarray:
        """u from the linear state v: each rigid node moved by (R - I) d instead of theta x d."""
        c = np.zeros_like(v)
        for item, (_, R) in zip(self.rigid, rotations):
            theta = item.to_global @ v[item.rotation_dofs]
            c[item.slave] = item.arms @ R.T - item.arms - np.cross(theta, item.arms)
        return self._chain(c)

    def _arm_derivatives(self, item, rotation):
        """(n, 3, 3): d(u_s)/d(global rotation) minus the linear map's -[d]x."""
        dtheta, R = rotation
        return -constraints.skew(item.arms @ R.T) @ tangent(dtheta) + constraints.skew(item.arms)

    def jacobian_correction(self, rotations) -> sp.csr_matrix | None:
        """D (n_full, n_free): du/dq - T."""
        if not self.rigid:
            return None
        blocks = []
        for item, rotation in zip(self.rigid, rotations):
            local = self._arm_derivatives(item, rotation).reshape(-1, 3)
            block = (sp.csr_matrix(local) @ item.rotation_rows).tocoo()
            blocks.append((item.slave.ravel()[block.row], block.col, block.data))
        rows, cols, vals = (np.concatenate(x) for x in zip(*blocks))
        D = sp.csr_matrix((vals, (rows, cols)), shape=self.dofmap.T.shape)
        return (D + self.C @ D).tocsr() if self.C is not None else D

    def constraint_stiffness(self, rotations, bases: list[Base], r: np.ndarray) -> sp.csr_matrix | None:
        """sum_i r_i d^2 u_i / dq^2 (n_free square): the forces on the rigid nodes turning with the reference."""
        if not self.rigid:
            return None
        f = r + self.C.T @ r if self.C is not None else r
        out = None
        for item, base, (dtheta, _) in zip(self.rigid, bases, rotations):
            B = (item.arms @ base.R.T).T @ f[item.slave]
            H = sp.csr_matrix(moment_hessian(dtheta, B))
            term = item.rotation_rows.T @ H @ item.rotation_rows
            out = term if out is None else out + term
        return out.tocsr()

    def prescribed_field(self, dof: int, rotations) -> np.ndarray:
        """du / d(value of prescribed DOF ``dof``) at the state: the linear unit field, turned where it rotates a
        rigid reference."""
        field_ = self.dofmap.unit_prescribed(dof)
        for item, rotation in zip(self.rigid, rotations):
            where = np.flatnonzero(item.rotation_dofs == dof)
            if len(where):
                c = np.zeros_like(field_)
                c[item.slave] = self._arm_derivatives(item, rotation) @ item.to_global[:, where[0]]
                field_ = field_ + self._chain(c)
        return field_

    def rebased(self, v: np.ndarray, bases: list[Base], rotations) -> list[Base]:
        """The bases for the next step: re-based on this state where its rotation from the base passed
        :data:`REBASE`."""
        return [Base(v[item.rotation_dofs].copy(), R) if np.linalg.norm(dtheta) > REBASE else base
                for item, base, (dtheta, R) in zip(self.rigid, bases, rotations)]

    def fitted(self, u: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """``u`` with each averaging reference's DOFs its nodes' finite rigid fit (``previous``: the last
        reported state, whose rotations a turn beyond pi continues)."""
        u = u.copy()
        nodes_u = u[: self.dofmap.n_node_dofs].reshape(-1, 3)
        for ref in self.averaging:
            rd = ref.dofs(self.dofmap.n_node_dofs)
            t, rotvec, _ = fitted_motion(self.points[ref.nodes], nodes_u[ref.nodes], ref.weights, ref.position)
            if previous is not None:
                rotvec = unwrap(rotvec, ref.to_local[3:, 3:].T @ previous[rd[3:]])
            u[rd] = ref.to_local @ np.concatenate([t, rotvec])
        return u

    def limitations(self, u: np.ndarray, rotations, external: np.ndarray) -> list[tuple[str, str, float, float]]:
        """(reference, coupling, relative error, rotation in rad) of each load the finite couplings carry only approximately at this state:
        a moment on a rigid reference turned off its axis (:func:`moment_axis_error`), a moment (or a force off
        the region's centroid) spread by an averaging reference as dead nodal forces (:func:`couple_error`)."""
        out = []
        for item, (dtheta, _) in zip(self.rigid, rotations):
            moment = item.to_global @ external[item.rotation_dofs]
            if np.any(moment):
                out.append((item.ref.name, "rigid", moment_axis_error(dtheta, moment),
                            float(np.linalg.norm(item.to_global @ u[item.rotation_dofs]))))
        nd = self.dofmap.n_node_dofs
        nodes_u = u[:nd].reshape(-1, 3)
        for ref in self.averaging:
            rd = ref.dofs(nd)
            load = external[rd]
            if not np.any(load) or self.C is None:
                continue
            spread = (self.C[rd, :nd].T @ load).reshape(-1, 3)[ref.nodes]
            force_moment = ref.to_local.T @ load
            t, rotvec, centre = fitted_motion(self.points[ref.nodes], nodes_u[ref.nodes], ref.weights, ref.position)
            x = self.points[ref.nodes] + nodes_u[ref.nodes]
            span = float(np.sqrt(np.mean(np.sum((x - centre) ** 2, axis=1))))
            out.append((ref.name, "averaging", couple_error(x, spread, force_moment[:3], force_moment[3:],
                                                            ref.position + t, centre, span),
                        float(np.linalg.norm(rotvec))))
        return out
