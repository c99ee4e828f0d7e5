"""Actuators as parts of a stage: what a drive adds at an actuator port, as stiffnesses in the port's local
axes (x = the push axis).  The push axis is a spring in series with the drive's rod (the rod holds its
position: a walking piezo at rest, a stack at constant voltage), the other five DOFs springs to ground
(the drive's own guidance of its rod).  SI: N/m, N*m/rad.

* ``walking_piezo`` — a walking (stepping) piezo linear drive of the PI N-216 NEXLINE class.  Push axis:
  100 N/um, the class's published stiffness (PI lists only push force, holding force and this one).  The
  rod's guidance is the preloaded piezo legs and the housing, for which no data sheet gives numbers;
  plausible values from the legs' stack and shear stiffness: 50 N/um laterally (the legs' clamping and
  shear direction alike), 20 N*m/rad about the push axis (legs ~10 mm apart across the rod), 1500 N*m/rad
  about the two lateral axes (leg pairs ~25 mm apart along it).
* ``piezo_stack`` — a multilayer stack with a flexure or ball tip (the usual way to keep shear off a stack):
  100 N/um along its axis (a 10 x 10 mm, 18 mm stack), 1 N/um laterally and 2 N*m/rad about every axis (the
  tip's decoupling flexure).
* ``pusher`` — a frictionless pusher: the push axis held rigidly, the other five DOFs free (flexdesign's
  port model before 0.5.0; the paper's rigid-lever picture of J takes the stage's own constraints only).
* ``rigid`` — every DOF of the port held (a bound: the stiffest guidance a drive could give).

A description may override any of the numbers (``[actuator]``, or an ``actuator`` table per ``[[port]]``).
"""

from __future__ import annotations

from dataclasses import dataclass

RIGID = None  # an axial stiffness of None: the push axis held (no series spring)


@dataclass(frozen=True)
class Drive:
    """A drive at a port: ``axial`` N/m in series along the push axis (None: held rigidly), ``lateral`` (local
    y, z) N/m and ``rotational`` (about local x, y, z) N*m/rad to ground (None: held; 0: free)."""

    name: str
    axial: float | None
    lateral: tuple  # (y, z)
    rotational: tuple  # (x, y, z)
    source: str = ""

    def springs(self) -> tuple:
        """Six stiffnesses of the ground springs in the port's axes (x is the series spring, not here: 0)."""
        return (0.0, *(v or 0.0 for v in self.lateral), *(v or 0.0 for v in self.rotational))

    def held(self) -> tuple:
        """The port DOFs the drive holds rigidly (0..5)."""
        axis = (0,) if self.axial is RIGID else ()
        rest = tuple(k + 1 for k, v in enumerate(self.lateral) if v is None) + \
            tuple(k + 3 for k, v in enumerate(self.rotational) if v is None)
        return axis + rest


DRIVES = {
    "walking_piezo": Drive("walking_piezo", 100e6, (50e6, 50e6), (20.0, 1500.0, 1500.0),
                           "PI N-216 NEXLINE class: 100 N/um axial (data sheet); guidance plausible, not published"),
    "piezo_stack": Drive("piezo_stack", 100e6, (1e6, 1e6), (2.0, 2.0, 2.0),
                         "multilayer stack with a decoupling tip: plausible class values"),
    "pusher": Drive("pusher", RIGID, (0.0, 0.0), (0.0, 0.0, 0.0), "frictionless pusher: push axis held, rest free"),
    "rigid": Drive("rigid", RIGID, (None, None), (None, None, None), "every port DOF held"),
}
