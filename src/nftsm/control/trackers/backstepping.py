"""The paper's back-stepping kinematic law, eq (7), as the default kinematic tracker.

Its gains are the scenario's ``kinematic.k1, k2, k3`` (the paper's symbols, kept at the top of
the ``[kinematic]`` table), so it has no table of its own. The kernel computes its command and
the closed-form rate of eq (7) inline (:func:`nftsm.kernel.closed_loop.speed_errors`); the command
registered here is the same eq (7), for code that calls a tracker through the registry.
"""

from __future__ import annotations

from nftsm.control.kinematic import backstepping_velocity
from nftsm.control.tracking import compiled_taking_functions, register_tracker
from nftsm.dynamics.robot import pose_error


@compiled_taking_functions
def backstepping_command(sampler, params, t, x, y, theta, v, w, settings):
    """Eq (7) at the pose error (5) of the reference at ``t``; ``settings`` is ``(k1, k2, k3)``."""
    x_r, y_r, theta_r, v_r, w_r, _, _ = sampler(t, params)
    x_e, y_e, theta_e = pose_error(x, y, theta, x_r, y_r, theta_r)
    return backstepping_velocity(x_e, y_e, theta_e, v_r, w_r, settings[0], settings[1], settings[2])


def lower_gains(settings, scenario) -> list[float]:
    """The block ``(k1, k2, k3)``: the scenario's ``kinematic`` gains."""
    k = scenario.kinematic
    return [k.k1, k.k2, k.k3]


register_tracker("backstepping", backstepping_command, lower=lower_gains, closed_form_rate=True,
                 description="The paper's back-stepping law, eq (7), with the closed-form rate of V_c (gains kinematic.k1-k3).")
