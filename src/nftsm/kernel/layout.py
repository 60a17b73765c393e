"""Layout of the flat arrays the compiled kernel works on.

A scenario is lowered once into a parameter vector (float64, one row per robot in a batch) and a
state vector. Every index is named here and nowhere else, so the builder
(:mod:`nftsm.kernel.lowering`) and the kernel (:mod:`nftsm.kernel.closed_loop`) cannot disagree.

Parameter vector: the fixed fields named in ``_names`` (``P_<NAME>``), then three
variable-length blocks whose offsets are stored in the fixed part: RBF centres
(``2 * nodes * inputs``), band-limited noise components (``3 * 2 * components``: angular
frequencies then phases) and the reference spline (breakpoints, then x and y coefficients).

State vector (per robot)::

    reduced plant: x, y, theta, v, w                       (PLANT_DIM_REDUCED = 5)
    full plant:    x, y, theta, x_dot, y_dot, theta_dot      (PLANT_DIM_FULL = 6)
    then the controller's own state: RBF weights W1 (n), W2 (n),
    two integrals of the speed errors, two auxiliary states (super-twisting integral,
    PID derivative filter or disturbance-observer state, by law)
"""

from __future__ import annotations

# --- parameter vector -------------------------------------------------------------------------
_names = [
    # plant
    "PLANT_KIND", "R", "WHEEL_RADIUS", "MASS", "INERTIA", "CONSTRAINT_SIGN",
    # the controller's model of the robot (the plant's times the mismatch factors)
    "MODEL_R", "MODEL_WHEEL_RADIUS", "MODEL_MASS", "MODEL_INERTIA",
    # reference
    "REF_KIND", "REF_SPEED", "REF_ANGULAR_SPEED", "REF_AMPLITUDE", "REF_FREQUENCY", "REF_HEADING", "REF_SIZE",
    "SPLINE_OFFSET", "SPLINE_SEGMENTS",
    # kinematic law (7)
    "K1", "K2", "K3",
    # torque law
    "CTRL_KIND", "ALPHA", "BETA", "P", "Q", "G", "H", "SMC_C", "SMC_K", "VC_RATE_EXACT",
    "SWITCH", "BOUNDARY_LAYER", "ST_K1", "ST_K2", "PID_KP", "PID_KI", "PID_KD", "PID_TF", "DOB_GAIN",
    "SINGULARITY_LIMIT",
    # estimator
    "EST_KIND", "NODES", "WIDTH", "GAIN1", "GAIN2", "KERNEL", "EST_INPUTS", "CENTRES_OFFSET",
    "EST_INPUT_0", "EST_INPUT_1", "EST_INPUT_2", "EST_INPUT_3", "EST_INPUT_4", "EST_INPUT_5", "EST_INPUT_6", "EST_INPUT_7",
    # disturbance (a bit mask of kinds, summed)
    "DIST_MASK", "DIST_A1", "DIST_A2", "DIST_A3", "DIST_PHASE_1", "DIST_PHASE_2", "DIST_PHASE_3",
    "CONST_1", "CONST_2", "CONST_3",
    "STEP_1", "STEP_2", "STEP_3", "STEP_START", "STEP_END",
    "SIN_AMP_1", "SIN_AMP_2", "SIN_AMP_3", "SIN_FREQ_1", "SIN_FREQ_2", "SIN_FREQ_3", "SIN_PHASE_1", "SIN_PHASE_2", "SIN_PHASE_3",
    "NOISE_AMP_1", "NOISE_AMP_2", "NOISE_AMP_3", "NOISE_COMPONENTS", "NOISE_OFFSET",
    # sensors (sampled control only)
    "SENSOR_STD_X", "SENSOR_STD_Y", "SENSOR_STD_THETA", "SENSOR_STD_V", "SENSOR_STD_W", "SENSOR_SEED",
    # actuators
    "TORQUE_LIMIT", "RATE_LIMIT",
    # simulation
    "DT", "CONTROL_SAMPLED", "SAMPLE_EVERY", "DELAY_SAMPLES", "STATE_BOUND",
]
for _i, _n in enumerate(_names):
    globals()["P_" + _n] = _i
PARAMETER_NAMES = tuple(_names)
P_FIXED = len(_names)
MAX_ESTIMATOR_INPUTS = 8
MAX_DELAY_SAMPLES = 1000

# --- codes ---------------------------------------------------------------------------------
PLANT_REDUCED = 0
PLANT_FULL = 1
PLANT_CODES = {"reduced": PLANT_REDUCED, "full": PLANT_FULL, "mujoco": PLANT_REDUCED}  # mujoco: reduced-layout state
PLANT_DIM_REDUCED = 5
PLANT_DIM_FULL = 6
CONTROLLER_STATES = 4  # two integrals, two auxiliary states

CTRL_NFTSM = 0
CTRL_PI_SMC = 1
CTRL_KINEMATIC_ONLY = 2
CTRL_SMC = 3
CTRL_SUPER_TWISTING = 4
CTRL_TSM = 5
CTRL_FTSM = 6
CTRL_PID = 7
CTRL_NFTSM_ROBUST = 8
CONTROLLER_CODES = {
    "nftsm": CTRL_NFTSM, "pi_smc": CTRL_PI_SMC, "kinematic_only": CTRL_KINEMATIC_ONLY, "smc": CTRL_SMC,
    "super_twisting": CTRL_SUPER_TWISTING, "tsm": CTRL_TSM, "ftsm": CTRL_FTSM, "pid": CTRL_PID,
    "nftsm_robust": CTRL_NFTSM_ROBUST,
}

SWITCH_SIGN = 0
SWITCH_SAT = 1
SWITCH_TANH = 2
SWITCH_CODES = {"sign": SWITCH_SIGN, "sat": SWITCH_SAT, "tanh": SWITCH_TANH}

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


def state_length(plant_kind: int, nodes: int) -> int:
    """Length of the state vector: plant states, ``2 * nodes`` RBF weights, 4 controller states."""
    return plant_dim(plant_kind) + 2 * nodes + CONTROLLER_STATES


# --- recorded signals (one column each) ------------------------------------------------------
SIGNALS = (
    "t", "x", "y", "theta", "x_r", "y_r", "theta_r", "v_r", "w_r",
    "x_e", "y_e", "theta_e", "v", "w", "v_c", "w_c", "e1", "e2",
    "tau1", "tau2", "tau1_cmd", "tau2_cmd", "delta1", "delta2", "delta_hat1", "delta_hat2", "s1", "s2", "xi1", "event",
)
for _i, _n in enumerate(SIGNALS):
    globals()["S_" + _n.upper()] = _i
N_SIGNALS = len(SIGNALS)
# a signals buffer also carries a small workspace (the estimator's input vector) after the signals
SIGNAL_BUFFER = N_SIGNALS + MAX_ESTIMATOR_INPUTS
