"""Layout of the flat arrays the compiled kernel works on.

A scenario is lowered once into a parameter vector (float64, one row per robot in a batch) and a
state vector. Every index is named here and nowhere else, so the builder
(:mod:`nftsm.kernel.lowering`) and the kernel (:mod:`nftsm.kernel.closed_loop`) cannot disagree.

Parameter vector: the fixed fields ``P_<NAME>`` (:data:`PARAMETER_NAMES`), then four
variable-length blocks whose offsets are stored in the fixed part: RBF centres
(``2 * nodes * inputs``), band-limited noise components (``3 * 2 * components``: angular
frequencies then phases), the reference spline (breakpoints, then x and y coefficients) and the
speed-loop law's lowered settings (:mod:`nftsm.control.registry`).

State vector (per robot)::

    reduced plant: x, y, theta, v, w                       (PLANT_DIM_REDUCED = 5)
    full plant:    x, y, theta, x_dot, y_dot, theta_dot      (PLANT_DIM_FULL = 6)
    then the controller's own state: RBF weights W1 (n), W2 (n), the disturbance
    observer's z1, z2 (OBSERVER_STATES = 2), then the law's own states (its
    ``state_names`` in the registry, P_LAW_STATES of them)
"""

from __future__ import annotations

# --- parameter vector -------------------------------------------------------------------------
# plant
P_PLANT_KIND = 0
P_R = 1
P_WHEEL_RADIUS = 2
P_MASS = 3
P_INERTIA = 4
P_CONSTRAINT_SIGN = 5
# the controller's model of the robot (the plant's times the mismatch factors)
P_MODEL_R = 6
P_MODEL_WHEEL_RADIUS = 7
P_MODEL_MASS = 8
P_MODEL_INERTIA = 9
# reference
P_REF_KIND = 10
P_REF_SPEED = 11
P_REF_ANGULAR_SPEED = 12
P_REF_AMPLITUDE = 13
P_REF_FREQUENCY = 14
P_REF_HEADING = 15
P_REF_SIZE = 16
P_SPLINE_OFFSET = 17
P_SPLINE_SEGMENTS = 18
# kinematic law (7)
P_K1 = 19
P_K2 = 20
P_K3 = 21
# speed loop: V_c' form; ideal velocity tracking (kinematic_only); the disturbance observer's bandwidth (0: off); the law's settings block (offset, length) and its state count
P_VC_RATE_EXACT = 22
P_IDEAL_VELOCITY = 23
P_OBSERVER_GAIN = 24
P_LAW_OFFSET = 25
P_LAW_SETTINGS = 26
P_LAW_STATES = 27
# estimator
P_EST_KIND = 28
P_NODES = 29
P_WIDTH = 30
P_GAIN1 = 31
P_GAIN2 = 32
P_KERNEL = 33
P_EST_INPUTS = 34
P_CENTRES_OFFSET = 35
P_EST_INPUT_0 = 36
P_EST_INPUT_1 = 37
P_EST_INPUT_2 = 38
P_EST_INPUT_3 = 39
P_EST_INPUT_4 = 40
P_EST_INPUT_5 = 41
P_EST_INPUT_6 = 42
P_EST_INPUT_7 = 43
# disturbance (a bit mask of kinds, summed)
P_DIST_MASK = 44
P_DIST_A1 = 45
P_DIST_A2 = 46
P_DIST_A3 = 47
P_DIST_PHASE_1 = 48
P_DIST_PHASE_2 = 49
P_DIST_PHASE_3 = 50
P_CONST_1 = 51
P_CONST_2 = 52
P_CONST_3 = 53
P_STEP_1 = 54
P_STEP_2 = 55
P_STEP_3 = 56
P_STEP_START = 57
P_STEP_END = 58
P_SIN_AMP_1 = 59
P_SIN_AMP_2 = 60
P_SIN_AMP_3 = 61
P_SIN_FREQ_1 = 62
P_SIN_FREQ_2 = 63
P_SIN_FREQ_3 = 64
P_SIN_PHASE_1 = 65
P_SIN_PHASE_2 = 66
P_SIN_PHASE_3 = 67
P_NOISE_AMP_1 = 68
P_NOISE_AMP_2 = 69
P_NOISE_AMP_3 = 70
P_NOISE_COMPONENTS = 71
P_NOISE_OFFSET = 72
# sensors (sampled control only)
P_SENSOR_STD_X = 73
P_SENSOR_STD_Y = 74
P_SENSOR_STD_THETA = 75
P_SENSOR_STD_V = 76
P_SENSOR_STD_W = 77
P_SENSOR_SEED = 78
# actuators
P_TORQUE_LIMIT = 79
P_RATE_LIMIT = 80
# simulation
P_DT = 81
P_CONTROL_SAMPLED = 82
P_SAMPLE_EVERY = 83
P_DELAY_SAMPLES = 84
P_STATE_BOUND = 85
# maths of the hot transcendentals (simulation.math): MATH_LIBM or MATH_FAST
P_MATH = 86
PARAMETER_NAMES = (
    "PLANT_KIND",
    "R",
    "WHEEL_RADIUS",
    "MASS",
    "INERTIA",
    "CONSTRAINT_SIGN",
    "MODEL_R",
    "MODEL_WHEEL_RADIUS",
    "MODEL_MASS",
    "MODEL_INERTIA",
    "REF_KIND",
    "REF_SPEED",
    "REF_ANGULAR_SPEED",
    "REF_AMPLITUDE",
    "REF_FREQUENCY",
    "REF_HEADING",
    "REF_SIZE",
    "SPLINE_OFFSET",
    "SPLINE_SEGMENTS",
    "K1",
    "K2",
    "K3",
    "VC_RATE_EXACT",
    "IDEAL_VELOCITY",
    "OBSERVER_GAIN",
    "LAW_OFFSET",
    "LAW_SETTINGS",
    "LAW_STATES",
    "EST_KIND",
    "NODES",
    "WIDTH",
    "GAIN1",
    "GAIN2",
    "KERNEL",
    "EST_INPUTS",
    "CENTRES_OFFSET",
    "EST_INPUT_0",
    "EST_INPUT_1",
    "EST_INPUT_2",
    "EST_INPUT_3",
    "EST_INPUT_4",
    "EST_INPUT_5",
    "EST_INPUT_6",
    "EST_INPUT_7",
    "DIST_MASK",
    "DIST_A1",
    "DIST_A2",
    "DIST_A3",
    "DIST_PHASE_1",
    "DIST_PHASE_2",
    "DIST_PHASE_3",
    "CONST_1",
    "CONST_2",
    "CONST_3",
    "STEP_1",
    "STEP_2",
    "STEP_3",
    "STEP_START",
    "STEP_END",
    "SIN_AMP_1",
    "SIN_AMP_2",
    "SIN_AMP_3",
    "SIN_FREQ_1",
    "SIN_FREQ_2",
    "SIN_FREQ_3",
    "SIN_PHASE_1",
    "SIN_PHASE_2",
    "SIN_PHASE_3",
    "NOISE_AMP_1",
    "NOISE_AMP_2",
    "NOISE_AMP_3",
    "NOISE_COMPONENTS",
    "NOISE_OFFSET",
    "SENSOR_STD_X",
    "SENSOR_STD_Y",
    "SENSOR_STD_THETA",
    "SENSOR_STD_V",
    "SENSOR_STD_W",
    "SENSOR_SEED",
    "TORQUE_LIMIT",
    "RATE_LIMIT",
    "DT",
    "CONTROL_SAMPLED",
    "SAMPLE_EVERY",
    "DELAY_SAMPLES",
    "STATE_BOUND",
    "MATH",
)
P_FIXED = len(PARAMETER_NAMES)
MAX_ESTIMATOR_INPUTS = 8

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

DIST_PAPER = 1
DIST_CONSTANT = 2
DIST_STEP = 4
DIST_SINUSOID = 8
DIST_NOISE = 16
DISTURBANCE_BITS = {"none": 0, "paper": DIST_PAPER, "constant": DIST_CONSTANT, "step": DIST_STEP, "sinusoid": DIST_SINUSOID, "noise": DIST_NOISE}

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
S_T = 0
S_X = 1
S_Y = 2
S_THETA = 3
S_X_R = 4
S_Y_R = 5
S_THETA_R = 6
S_V_R = 7
S_W_R = 8
S_X_E = 9
S_Y_E = 10
S_THETA_E = 11
S_V = 12
S_W = 13
S_V_C = 14
S_W_C = 15
S_E1 = 16
S_E2 = 17
S_TAU1 = 18
S_TAU2 = 19
S_TAU1_CMD = 20
S_TAU2_CMD = 21
S_DELTA1 = 22
S_DELTA2 = 23
S_DELTA_HAT1 = 24
S_DELTA_HAT2 = 25
S_S1 = 26
S_S2 = 27
S_XI1 = 28
S_EVENT = 29
N_SIGNALS = len(SIGNALS)
# a signals buffer also carries a small workspace after the signals: the estimator's input
# vector, then the speed-loop law's four outputs
LAW_OUTPUT = N_SIGNALS + MAX_ESTIMATOR_INPUTS
SIGNAL_BUFFER = LAW_OUTPUT + 4
