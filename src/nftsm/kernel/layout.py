"""Layout of the flat arrays the compiled kernel works on.

A scenario is lowered once into a parameter vector (float64, one row per robot in a batch) and a
state vector. Every index is named here and nowhere else, so the builder
(:mod:`nftsm.kernel.lowering`) and the kernel (:mod:`nftsm.kernel.closed_loop`) cannot disagree.

Parameter vector: the fixed fields of :data:`FIXED_FIELDS`, in order, then the variable-length
blocks of :data:`BLOCKS`, each located by two fixed fields ``P_<BLOCK>_OFFSET`` and
``P_<BLOCK>_LENGTH``: the RBF centres (``2 * nodes * inputs``), the reference kind's block, the
disturbance kinds' blocks (:mod:`nftsm.kernel.kinds`), the speed-loop law's lowered settings
(:mod:`nftsm.control.registry`) and the kinematic tracker's (:mod:`nftsm.control.tracking`). The module's constants ``P_<NAME>`` (``P_K1``, ``P_LAW_OFFSET``)
are made from the declaration below, the index of each name in it.

State vector (per robot)::

    reduced plant: x, y, theta, v, w                       (PLANT_DIM_REDUCED = 5)
    full plant:    x, y, theta, x_dot, y_dot, theta_dot      (PLANT_DIM_FULL = 6)
    then the controller's own state: RBF weights W1 (n), W2 (n), the disturbance
    observer's z1, z2 (OBSERVER_STATES = 2), then the law's own states (its
    ``state_names`` in the registry, P_LAW_STATES of them)
"""

from __future__ import annotations

MAX_ESTIMATOR_INPUTS = 8

#: The fixed fields of the parameter vector, in order: ``(name, meaning)``; ``P_<name>`` is the index.
FIXED_FIELDS = (
    ("PLANT_KIND", "plant code: PLANT_REDUCED or PLANT_FULL"),
    ("R", "half axle R (m)"),
    ("WHEEL_RADIUS", "wheel radius r (m)"),
    ("MASS", "mass m (kg)"),
    ("INERTIA", "yaw inertia I (kg m^2)"),
    ("CONSTRAINT_SIGN", "full plant: +1 the corrected constraint force, -1 the printed one"),
    ("MODEL_R", "the controller's model of R (the plant's times the mismatch factor)"),
    ("MODEL_WHEEL_RADIUS", "the controller's model of r"),
    ("MODEL_MASS", "the controller's model of m"),
    ("MODEL_INERTIA", "the controller's model of I"),
    ("K1", "kinematic gain k1 of eq (7)"),
    ("K2", "kinematic gain k2 of eq (7)"),
    ("K3", "kinematic gain k3 of eq (7)"),
    ("VC_RATE_EXACT", "1: V_c' with the reference's own rates; 0: the printed form"),
    ("IDEAL_VELOCITY", "1: the law commands speeds and the plant is eq (4) (kinematic_only)"),
    ("OBSERVER_GAIN", "the disturbance observer's bandwidth (1/s); 0: off"),
    ("LAW_STATES", "number of the law's own states"),
    ("EST_KIND", "estimator code: EST_NONE or EST_RBF"),
    ("NODES", "RBF nodes per channel"),
    ("WIDTH", "RBF width b"),
    ("GAIN1", "adaptation gain of channel 1"),
    ("GAIN2", "adaptation gain of channel 2"),
    ("KERNEL", "RBF kernel code (nftsm.control.rbf.KERNEL_CODES)"),
    ("EST_INPUTS", "number of network inputs"),
    *((f"EST_INPUT_{k}", f"code of network input {k} (INPUT_*)") for k in range(MAX_ESTIMATOR_INPUTS)),
    ("DISTURBED", "1 when a disturbance acts on the plant"),
    ("SENSOR_STD_X", "sensor noise of x (m)"),
    ("SENSOR_STD_Y", "sensor noise of y (m)"),
    ("SENSOR_STD_THETA", "sensor noise of theta (rad)"),
    ("SENSOR_STD_V", "sensor noise of v (m/s)"),
    ("SENSOR_STD_W", "sensor noise of w (rad/s)"),
    ("SENSOR_SEED", "seed of the sensor noise"),
    ("TORQUE_LIMIT", "|tau| limit (N m)"),
    ("RATE_LIMIT", "|d tau / dt| limit (N m / s)"),
    ("DT", "integration step (s)"),
    ("CONTROL_SAMPLED", "1: sampled control; 0: continuous"),
    ("SAMPLE_EVERY", "integration steps per control sample"),
    ("DELAY_SAMPLES", "command delay in samples"),
    ("STATE_BOUND", "a state beyond this magnitude stops the run"),
    ("MATH", "maths of the hot transcendentals: MATH_LIBM or MATH_FAST"),
    ("TRACKER", "kinematic tracker: TRACKER_CLOSED_FORM (eq (7) inline) or TRACKER_FUNCTION (the run's tracker function)"),
    ("ANTI_WINDUP", "1: the law's first two states, the integrals of e1 and e2, are held while a torque saturates"),
)

#: The variable-length blocks after the fixed fields, in order: ``(name, what it holds)``.
BLOCKS = (
    ("CENTRES", "the RBF centres, shape (2, nodes, inputs)"),
    ("REFERENCE", "the reference kind's lowered settings"),
    ("DISTURBANCE", "the disturbance kinds' boundaries, then their lowered settings"),
    ("LAW", "the speed-loop law's lowered settings"),
    ("TRACKER", "the kinematic tracker's lowered settings"),
)

PARAMETER_NAMES = tuple(name for name, _ in FIXED_FIELDS) + tuple(
    f"{block}_{part}" for block, _ in BLOCKS for part in ("OFFSET", "LENGTH"))
"""Every fixed field, in index order (the blocks' offsets and lengths last)."""
for _index, _name in enumerate(PARAMETER_NAMES):
    globals()[f"P_{_name}"] = _index
del _index, _name
P_FIXED = len(PARAMETER_NAMES)


# --- codes ---------------------------------------------------------------------------------
MATH_LIBM = 0
MATH_FAST = 1
MATH_CODES = {"libm": MATH_LIBM, "fast": MATH_FAST}
PLANT_REDUCED = 0
PLANT_FULL = 1
PLANT_CODES = {"reduced": PLANT_REDUCED, "full": PLANT_FULL, "mujoco": PLANT_REDUCED}  # mujoco: reduced-layout state
PLANT_DIM_REDUCED = 5
PLANT_DIM_FULL = 6
OBSERVER_STATES = 2  # the disturbance observer's z1, z2 (zero and unused when it is off)

TRACKER_CLOSED_FORM = 0
TRACKER_FUNCTION = 1

EST_NONE = 0
EST_RBF = 1
ESTIMATOR_CODES = {"none": EST_NONE, "rbf": EST_RBF}

INPUT_E = 0
INPUT_V = 1
INPUT_W = 2
INPUT_SIN_THETA = 3
INPUT_COS_THETA = 4
INPUT_SIN_T = 5
INPUT_COS_T = 6
ESTIMATOR_INPUT_CODES = {
    "e": INPUT_E, "v": INPUT_V, "w": INPUT_W, "sin_theta": INPUT_SIN_THETA, "cos_theta": INPUT_COS_THETA,
    "sin_t": INPUT_SIN_T, "cos_t": INPUT_COS_T,
}


EVENT_NONE = 0
EVENT_SINGULAR = 1


def plant_dim(plant_kind: int) -> int:
    """Number of plant states for a plant code."""
    return PLANT_DIM_FULL if plant_kind == PLANT_FULL else PLANT_DIM_REDUCED


def state_length(plant_kind: int, nodes: int, law_states: int) -> int:
    """Length of the state vector: plant states, ``2 * nodes`` RBF weights, the observer's 2 and the law's own."""
    return plant_dim(plant_kind) + 2 * nodes + OBSERVER_STATES + law_states


# --- recorded signals (one column each) ------------------------------------------------------
SIGNALS = (
    "t", "x", "y", "theta", "x_r", "y_r", "theta_r", "v_r", "w_r",
    "x_e", "y_e", "theta_e", "v", "w", "v_c", "w_c", "e1", "e2",
    "tau1", "tau2", "tau1_cmd", "tau2_cmd", "delta1", "delta2", "delta_hat1", "delta_hat2", "s1", "s2", "xi1", "event",
)
"""The recorded signals, one column each; ``S_<NAME>`` (``S_X_E``, ``S_TAU1_CMD``) is the index of each."""
for _index, _name in enumerate(SIGNALS):
    globals()[f"S_{_name.upper()}"] = _index
del _index, _name
N_SIGNALS = len(SIGNALS)
# a signals buffer also carries a small workspace after the signals: the estimator's input
# vector, then the speed-loop law's four outputs
LAW_OUTPUT = N_SIGNALS + MAX_ESTIMATOR_INPUTS
SIGNAL_BUFFER = LAW_OUTPUT + 4
