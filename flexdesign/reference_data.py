"""Published numbers flexdesign reproduces (the source papers in ../shared/seeds), in SI units.

Li, Zhang, Lennox, Arvin (2021), Mech. Syst. Signal Process. 155, 107603 (``000_...txt``):
section 4.1 prints M_S2P (um, urad) and J; section 2.1 the ANSYS modes; section 4.2 the coupling;
section 4.1 the WPA and controller constants.
"""

from __future__ import annotations

import numpy as np

LI2021_SENSOR_RADIUS = 173.75e-3  # m: what the printed M_S2P implies (2 / (3 r) = 3.836930 urad/um)
LI2021_LEVER_RATIO = 0.4  # of the actuator's stroke, passed on by each lever (rigid picture of J)
LI2021_SENSOR_TO_ACTUATOR = 0.9704  # sensor radius / actuator (lever output) radius
LI2021_MODES_HZ = {"ry": 173.19, "rx": 173.27, "z": 193.68}
LI2021_POSE_RANGE = (80e-6, 120e-6, 120e-6)  # +- z m, theta_x rad, theta_y rad
LI2021_COUPLING_RATIO = {"x": 1600.0, "y": 1333.0}  # z : x and z : y (section 4.2)
LI2021_K_A = 1810e-6  # m/s per unit input (WPA speed gain)
LI2021_T_A = 0.00049  # s (WPA inertial constant)
LI2021_SMC = {"gamma": 200.0, "beta": 6000.0, "eta": 1.15, "lam": 150.0, "delta": 20000.0}


# The Xiao & Li 3-PUU stage (001_467ba3f119a90a0c.txt) prints no masses or stiffnesses; these are
# plausible for its build (a 0.2 kg platform, three 45-deg limbs on 120-deg centres, voice coils with a
# +-500 um range) and are what ``plant = "xiao_3puu"`` uses:
XIAO_3PUU = {
    "mass_kg": 0.35,  # eq. (13): M + 3/4 m_l (0.2 kg + 3/4 x 0.05 kg) plus the P joints' coils, 0.1 kg
    "stiffness_n_per_m": (2.0e4, 2.0e4, 4.0e4),  # x, y, z: 10 N for 500 um laterally
    "damping_ratio": 0.01,  # structural, per axis
    "limb_angle_rad": float(np.radians(45.0)),  # of each limb's c_3 to the base plane
    "limb_azimuths_rad": tuple(float(a) for a in np.radians([0.0, 120.0, 240.0])),
}
XIAO_HELIX = {"radius_m": 500e-6, "height_m": 400e-6}  # the contouring test (section V)


def m_s2p(radius: float) -> np.ndarray:
    """Eq. (2): pose [Z (m), theta_x (rad), theta_y (rad)] from three sensor readings (m).

    >>> np.round(m_s2p(173.75e-3)[1:], 6).tolist()  # rad/m = urad/um: the paper's printed rows 2 and 3
    [[-3.83693, 1.918465, 1.918465], [0.0, -3.322879, 3.322879]]
    """
    r = radius
    return np.array([[1 / 3, 1 / 3, 1 / 3],
                     [-2 / (3 * r), 1 / (3 * r), 1 / (3 * r)],
                     [0.0, -1 / (np.sqrt(3) * r), 1 / (np.sqrt(3) * r)]])


def li2021_j(rho: float = LI2021_SENSOR_TO_ACTUATOR, ratio: float = LI2021_LEVER_RATIO) -> np.ndarray:
    """The paper's J: a rigid platform on three supports, each sensor opposite its actuator at ``rho``
    of the actuator radius, each lever passing on ``ratio`` of the stroke:
    J_ii = ratio (1 - 2 rho) / 3, J_ij = ratio (1 + rho) / 3 (eigenvalues 0.400, -0.388, -0.388)."""
    J = np.full((3, 3), ratio * (1 + rho) / 3)
    np.fill_diagonal(J, ratio * (1 - 2 * rho) / 3)
    return J


def papers() -> dict:
    """The published figures a stage description may set itself beside (``paper = "li2021"``)."""
    return {"li2021": {"source": "Li et al. 2021, section 4.1 and 2.1", "J": li2021_j().tolist(),
                       "M_S2P": m_s2p(LI2021_SENSOR_RADIUS).tolist(), "modes_hz": LI2021_MODES_HZ,
                       "coupling_ratio": LI2021_COUPLING_RATIO}}
