"""Actuator ports with their drives (:mod:`flexdesign.drives`): what a drive changes in a model's fixes and
springs, for a monolithic model and a stage from superelements alike.

A drive with a series spring on the push axis frees the port's x (the kind holds it rigidly by default) and
grounds it through the spring k: the rod at rest is ground, a unit stroke of the rod is a force k on the
port.  Its guidance grounds the other DOFs through springs (or holds them: a ``rigid`` drive).  A port
without a drive stays as the kind made it: its push axis held (a frictionless pusher).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..inputs import FixSpec, SpringSpec


@dataclass(frozen=True)
class DrivenPorts:
    fixes: list  # FixSpec: the kind's or the file's, the freed push axes removed, a rigid drive's added
    springs: list  # SpringSpec: each drive's guidance and series spring, in its port's axes
    series: dict  # port name -> the series spring N/m (ports driven through one)
    drives: dict  # port name -> its Drive (or None)


def drive_ports(ports: list, default_drive, fixes: list) -> DrivenPorts:
    fixes, springs, series, drives = list(fixes), [], {}, {}
    for port in ports:
        drive = port.drive or default_drive
        drives[port.name] = drive
        if drive is None:
            continue
        held = set(drive.held())
        if drive.axial is not None:  # the push axis through the series spring, not held
            series[port.name] = float(drive.axial)
            fixes = [_without(f, port.reference, 0) for f in fixes]
            fixes = [f for f in fixes if f is not None]
        stiffness = [v * port.guidance_scale for v in drive.springs()]
        stiffness[0] = float(drive.axial) if drive.axial is not None else 0.0
        springs.append(SpringSpec(port.reference, tuple(stiffness)))
        extra = sorted(held - {d for f in fixes if f.reference == port.reference for d in f.dofs})
        if extra:
            fixes.append(FixSpec(dofs=tuple(extra), reference=port.reference))
    return DrivenPorts(fixes, springs, series, drives)


def _without(fix: FixSpec, reference: str, dof: int):
    """``fix`` with ``dof`` of ``reference`` no longer held (None when nothing is left of it)."""
    if fix.reference != reference or dof not in fix.dofs:
        return fix
    keep = [k for k, d in enumerate(fix.dofs) if d != dof]
    if not keep:
        return None
    values = None if fix.values is None else tuple(fix.values[k] for k in keep)
    return replace(fix, dofs=tuple(fix.dofs[k] for k in keep), values=values)


def describe(drive) -> dict | None:
    """What ``results.json`` records of a port's drive."""
    if drive is None:
        return {"type": "pusher (the kind's default)", "axial_stiffness_n_per_m": None}
    return {"type": drive.name, "axial_stiffness_n_per_m": drive.axial,
            "lateral_stiffness_n_per_m": list(drive.lateral), "rotational_stiffness_nm_per_rad": list(drive.rotational),
            "source": drive.source}
