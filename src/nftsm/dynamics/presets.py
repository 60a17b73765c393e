"""Robot presets: the parameters ``R, r, m, I`` of real or published robots, with their sources.

``robot.preset`` in a scenario picks one; a field ``robot.R``, ``robot.r``, ``robot.m`` or
``robot.I`` given explicitly in the same scenario wins over the preset's value (the preset
fills only the fields that are absent). See docs/paper-decisions.md#d19.

=====================  ==========  ==========  ========  ===============  ===========  ============
preset                 R (m)       r (m)       m (kg)    I (kg m^2)       v_max (m/s)  w_max (rad/s)
=====================  ==========  ==========  ========  ===============  ===========  ============
``paper``              2           1           1         1                --           --
``turtlebot3_burger``  0.080       0.033       1.0       4.227e-3 (est.)  0.22         2.84
=====================  ==========  ==========  ========  ===============  ===========  ============

Sources
-------
``paper``
    The paper's Section 5 (its simulation values; docs/paper-decisions.md#d1).
``turtlebot3_burger``
    ROBOTIS TurtleBot3 Burger specifications (ROBOTIS e-manual, TurtleBot3 "Features /
    Specifications"): wheel radius 33 mm (66 mm wheels), track width (distance between the
    wheels) 160 mm, so the half axle ``R = 0.080`` m; mass 1 kg including the battery
    (the e-manual lists "approximately 1 kg"); footprint 138 mm x 178 mm (W x L); maximum
    translational speed 0.22 m/s and maximum rotational speed 2.84 rad/s.

    The yaw inertia is **not** in the specifications. The value used is an estimate: a uniform
    box of the footprint, ``I = m (a^2 + b^2) / 12`` with ``a = 0.138`` m, ``b = 0.178`` m and
    ``m = 1.0`` kg, giving ``I = 4.227e-3`` kg m^2. For comparison, the base_link inertial of
    the ROBOTIS URDF (``turtlebot3_description``, as copied in public repositories; not checked
    against ROBOTIS's own repository here) is 0.826 kg with ``izz = 2.0e-3`` kg m^2, plus two
    wheels of 0.0285 kg at 0.080 m (about 3.6e-4 kg m^2), about 2.4e-3 kg m^2 for 0.88 kg.
    The box spreads the mass to the footprint's edges, so it is the larger of the two; the
    mismatch ``mismatch.I`` (a factor on the controller's model) explores the difference.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotPreset:
    """One robot's parameters (SI units) and the speed limits its maker gives (``inf``: none given).

    Parameters
    ----------
    R, r, m, I : float
        Half axle (m), wheel radius (m), mass (kg), yaw inertia about the centre (kg m^2).
    max_speed : float
        Maximum forward speed (m/s).
    max_angular_speed : float
        Maximum yaw rate (rad/s).
    source : str
        Where the numbers come from (short; the module docstring has the details).
    """

    R: float
    r: float
    m: float
    I: float
    max_speed: float
    max_angular_speed: float
    source: str

    def fields(self) -> dict[str, float]:
        """The scenario fields the preset fills: ``{"R": ..., "r": ..., "m": ..., "I": ...}``."""
        return {"R": self.R, "r": self.r, "m": self.m, "I": self.I}


def _box_yaw_inertia(mass: float, width: float, length: float) -> float:
    """Yaw inertia of a uniform box of the given footprint about its centre."""
    return mass * (width**2 + length**2) / 12.0


ROBOT_PRESETS: dict[str, RobotPreset] = {
    "paper": RobotPreset(R=2.0, r=1.0, m=1.0, I=1.0, max_speed=float("inf"), max_angular_speed=float("inf"),
                         source="the paper's Section 5"),
    "turtlebot3_burger": RobotPreset(
        R=0.160 / 2, r=0.066 / 2, m=1.0, I=_box_yaw_inertia(1.0, 0.138, 0.178), max_speed=0.22, max_angular_speed=2.84,
        source="ROBOTIS TurtleBot3 Burger specifications; I: uniform box of the 138 x 178 mm footprint",
    ),
}
"""The presets by name (``robot.preset``)."""
