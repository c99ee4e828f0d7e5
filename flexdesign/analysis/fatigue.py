"""High-cycle fatigue: a safety factor per hot spot, Goodman on the cycle's alternating and mean stress.

A linear model's stress scales with its load, so a cycle between the fractions ``min`` and ``max`` of a
load case whose nodal stress is sigma has, at every node,

* alternating stress  sigma_a = von Mises of the amplitude tensor (max - min) / 2 * sigma;
* mean stress         sigma_m = the *signed* von Mises of the mean tensor (max + min) / 2 * sigma: its
  von Mises with the sign of its first invariant (tension-dominated positive, compression-dominated
  negative; the usual signed equivalent for multiaxial Goodman);

and the Goodman safety factor n = 1 / (sigma_a / Se + sigma_m / Sut) where the mean is tensile, and
n = Se / sigma_a where it is compressive (a compressive mean earns no credit: Shigley's practice).  Se is
the material's endurance limit at its stated cycles (a data sheet's polished specimens unless the file's
own [material] says otherwise: the result names it and says no surface, size or reliability factor is
applied), Sut its ultimate strength.  Over a stage's or guider's working range the cycle runs at every
corner of it, and a node's factor is its smallest over the corners.

Hot spots: the mesh's connected patches of nodes whose factor is within HOT_SPOT_BAND of the smallest,
each reported at its own weakest node (a notch hinge has two: its tension and compression sides).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..fe import stress

HOT_SPOT_BAND = 1.5  # a patch is a hot spot while its nodes' factors are within 1.5x the smallest
HOT_SPOTS = 8  # reported at most


def signed_von_mises(s: np.ndarray, von_mises: np.ndarray | None = None) -> np.ndarray:
    """Von Mises (Pa; ``von_mises`` when the caller has it) with the sign of the stress's first invariant (Voigt
    xx yy zz yz xz xy)."""
    trace = s[..., 0] + s[..., 1] + s[..., 2]
    return np.where(trace < 0, -1.0, 1.0) * (stress.von_mises(s) if von_mises is None else von_mises)


def goodman(alternating: np.ndarray, mean: np.ndarray, endurance: float, ultimate: float) -> np.ndarray:
    """The Goodman safety factor per point (Pa in; inf where nothing alternates and the mean is not tensile)."""
    with np.errstate(divide="ignore"):
        utilisation = alternating / endurance + np.maximum(mean, 0.0) / ultimate
        return np.where(utilisation > 0, 1.0 / np.where(utilisation > 0, utilisation, 1.0), np.inf)


def cycle_ends(cycle, working_range: bool) -> tuple[float, float, str]:
    """(min, max, what they are fractions of) for ``[analysis] cycle`` on a working range or the loads."""
    if cycle.named:
        return ((-1.0, 1.0, "each corner of the working range (full stroke, reversed about rest)") if working_range
                else (0.0, 1.0, "the file's loads (applied and removed)"))
    what = "each corner of the working range" if working_range else "the file's loads"
    return cycle.minimum, cycle.maximum, what


@dataclass
class Fatigue:
    """Accumulates the smallest factor per node over the load cases a cycle scales (one per corner)."""

    material: object
    lower: float
    upper: float
    of: str
    parts: dict = field(default_factory=dict)  # part name -> [PartField, factors, alternating, mean, case]
    materials: dict = field(default_factory=dict)  # part name -> its material
    missing: str | None = None  # a part's material without fatigue data
    nodes: dict = field(default_factory=dict)  # part name -> the nodes its arrays are at (None: all of them)

    @classmethod
    def for_cycle(cls, material, cycle, working_range: bool) -> "Fatigue":
        return cls(material, *cycle_ends(cycle, working_range))

    @property
    def has_data(self) -> bool:
        return bool(self.material.endurance_limit and self.material.ultimate_strength)

    def add(self, part, nodal_stress: np.ndarray, case: list | None = None, material=None, von_mises=None,
            nodes: np.ndarray | None = None):
        """One load case's nodal stress (n, 6) Pa on ``part`` (a PartField) of ``material`` (default the
        accumulator's), its von Mises stress when the caller has it; ``case`` names it (a corner's pose);
        ``nodes``: the stress is at these of the part's nodes only (the rest count as unstressed)."""
        material = material or self.material
        if not (material.endurance_limit and material.ultimate_strength):
            self.missing = material.name
            return
        vm = stress.von_mises(nodal_stress) if von_mises is None else von_mises
        svm = signed_von_mises(nodal_stress, vm)
        alternating = 0.5 * (self.upper - self.lower) * vm
        mean = 0.5 * (self.upper + self.lower) * svm + 0.0  # no -0 printed
        n = goodman(alternating, mean, material.endurance_limit, material.ultimate_strength)
        kept = self.parts.get(part.name)
        if kept is None:
            self.parts[part.name] = [part, n, alternating, mean, np.zeros(len(n), int), [case]]
            self.materials[part.name] = material
            self.nodes[part.name] = nodes
            return
        better = n < kept[1]
        kept[5].append(case)
        for k, new in ((1, n), (2, alternating), (3, mean)):
            kept[k] = np.where(better, new, kept[k])
        kept[4] = np.where(better, len(kept[5]) - 1, kept[4])

    def result(self) -> dict:
        """``results.json`` ``fatigue``: the smallest factor, the hot spots, what the figure assumes."""
        m = self.material
        out = {"criterion": "Goodman on the alternating von Mises and the signed (first-invariant) mean von Mises; "
                            "a compressive mean gets no credit",
               "cycle": {"min": self.lower, "max": self.upper, "of": self.of},
               "endurance_limit_pa": m.endurance_limit, "endurance_cycles": m.endurance_cycles,
               "ultimate_strength_pa": m.ultimate_strength, "source": m.fatigue_source or None,
               "factors_applied": "none (a data sheet's polished specimens: apply your surface, size and reliability "
                                  "factors through [material] endurance_limit)" if m.source != "inline" else "yours",
               "safety_factor": None, "hot_spots": []}
        if not self.has_data or self.missing:
            out["reason"] = (f"material {self.missing or m.name!r} has no endurance_limit and ultimate_strength (give "
                             "them in an inline [material] table)")
            return out
        spots = [spot for name, kept in self.parts.items()
                 for spot in _hot_spots(*_over_mesh(kept, self.nodes.get(name)), many=len(self.parts) > 1)]
        if len({mat.name for mat in self.materials.values()}) > 1:  # parts of other materials: each spot's
            for spot in spots:
                spot["material"] = self.materials[spot["part"]].name
        spots.sort(key=lambda s: s["safety_factor"])
        out["hot_spots"] = spots[:HOT_SPOTS]
        yielding = _yielding(spots, self.materials)
        if yielding:
            out["warning"] = yielding
        out["safety_factor"] = spots[0]["safety_factor"] if spots and np.isfinite(spots[0]["safety_factor"]) else None
        if out["safety_factor"] is None:
            out["reason"] = "nothing alternates and no mean stress is tensile (unloaded)"
        return out

    def weakest(self, band: float) -> dict:
        """Part name -> the nodes whose factor is within ``band`` (relative) of the part's smallest."""
        out = {}
        for name, (_, n, *_) in self.parts.items():
            finite = np.isfinite(n)
            if finite.any():
                weak = np.flatnonzero(finite & (n <= (1.0 + band) * n[finite].min()))
                at = self.nodes.get(name)
                out[name] = weak if at is None else at[weak]
        return out


def _over_mesh(kept: list, nodes: np.ndarray | None) -> list:
    """A part's accumulated arrays over every node of its mesh: those not evaluated unstressed (factor inf)."""
    if nodes is None:
        return kept
    part, n, alternating, mean, case, cases = kept
    size = part.mesh.n_nodes
    full = [np.full(size, np.inf), np.zeros(size), np.zeros(size), np.zeros(size, int)]
    for array, values in zip(full, (n, alternating, mean, case)):
        array[nodes] = values
    return [part, *full, cases]


def _yielding(spots: list, materials: dict) -> str | None:
    """Where a hot spot's cycle reaches yield (Langer's line: alternating + |mean| >= yield), Goodman's elastic
    cycling does not hold: it yields in the first cycles."""
    for spot in spots:
        material = materials[spot["part"]] if "part" in spot else next(iter(materials.values()))
        peak = spot["alternating_von_mises_pa"] + abs(spot["mean_signed_von_mises_pa"])
        if material.yield_strength and peak >= material.yield_strength:
            return (f"a hot spot's cycle reaches {peak / 1e6:.4g} MPa, beyond the yield strength "
                    f"{material.yield_strength / 1e6:.4g} MPa (Langer's line): it yields in the first cycles and the "
                    "Goodman factor, which assumes elastic cycling, does not hold there")
    return None


def _hot_spots(part, n, alternating, mean, case_index, cases, many: bool) -> list[dict]:
    """The connected patches of ``part``'s mesh whose factors are within HOT_SPOT_BAND of the part's smallest."""
    finite = np.isfinite(n)
    if not finite.any():
        return []
    hot = finite & (n <= HOT_SPOT_BAND * n[finite].min())
    elements = part.mesh.elements
    inside = hot[elements]  # (ne, nodes per element)
    touching = inside.sum(axis=1) > 1
    E, M = elements[touching], inside[touching]
    anchor = E[np.arange(len(E)), M.argmax(axis=1)]  # each element's hot nodes joined to its first
    rows, cols = np.repeat(anchor, M.sum(axis=1)), E[M]
    size = len(n)
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(size, size))
    _, label = connected_components(graph, directed=False)
    out = []
    for patch in np.unique(label[hot]):
        nodes = np.flatnonzero(hot & (label == patch))
        i = int(nodes[np.argmin(n[nodes])])
        spot = {"safety_factor": float(n[i]), "location_m": part.mesh.points[i].tolist(), "node": i,
                "alternating_von_mises_pa": float(alternating[i]), "mean_signed_von_mises_pa": float(mean[i]),
                "nodes": int(len(nodes))}
        if cases[case_index[i]] is not None:
            spot["pose"] = cases[case_index[i]]
        if many:
            spot["part"] = part.name
        out.append(spot)
    return out
