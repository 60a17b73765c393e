"""Which robots can share a lockstep chunk: the :class:`LaneShape` a kernel is compiled for, and
the key of robots that may run in one chunk.

A chunk's robots keep their own parameters (rows of the parameter block), so a chunk may mix
masses, gains, disturbance levels and initial states; what they must share is the code of the
lane loop (their :class:`LaneShape`: the law, the networks, the maths mode, the reference and
disturbance kinds, the offsets of the blocks), the time step, and the reference itself (the
chunk evaluates it once per time for all lanes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nftsm.kernel import layout as L


@dataclass(frozen=True)
class LaneShape:
    """What a lockstep kernel is compiled for: everything that decides the lane loop's code.

    Attributes
    ----------
    law : str
        The speed-loop law's name (:mod:`nftsm.control.registry`).
    law_offset, law_length, law_states : int
        Where the law's settings start in the parameter vector, their length and the length of
        the law's own state.
    nodes : int
        RBF nodes per channel (the state keeps ``2 * nodes`` weights).
    rbf : bool
        Whether the estimator is the paper's RBF networks (else none).
    kernel : int
        The RBF kernel code.
    centres_offset : int
        Where the RBF centres start in the parameter vector.
    fast : bool
        ``simulation.math == "fast"``.
    reference : str
        The reference kind (:mod:`nftsm.dynamics.references`).
    disturbances : tuple of (str, int, int)
        Each disturbance kind, in the registry's order, with the offset of its block in the
        parameter vector and its length (:mod:`nftsm.kernel.kinds`); empty: no disturbance.
    """

    law: str
    law_offset: int
    law_length: int
    law_states: int
    nodes: int
    rbf: bool
    kernel: int
    centres_offset: int
    fast: bool
    reference: str
    disturbances: tuple[tuple[str, int, int], ...] = ()

    @property
    def state_length(self) -> int:
        """Length of a robot's state vector."""
        return L.state_length(L.PLANT_REDUCED, self.nodes, self.law_states)

    @property
    def disturbed(self) -> bool:
        """Whether a disturbance acts on the plant."""
        return bool(self.disturbances)


#: The fixed fields :func:`lane_shape` reads: rows equal in them (and in the blocks' lengths) have
#: equal shapes (a test changes every other field).
SHAPE_FIELDS = (L.P_EST_KIND, L.P_EST_INPUTS, L.P_EST_INPUT_0, L.P_PLANT_KIND, L.P_CONTROL_SAMPLED, L.P_IDEAL_VELOCITY,
                L.P_OBSERVER_GAIN, L.P_LAW_OFFSET, L.P_LAW_LENGTH, L.P_LAW_STATES, L.P_NODES, L.P_KERNEL,
                L.P_CENTRES_OFFSET, L.P_MATH, L.P_DISTURBED, L.P_DISTURBANCE_OFFSET, L.P_DISTURBANCE_LENGTH,
                L.P_REFERENCE_OFFSET, L.P_REFERENCE_LENGTH, L.P_TRACKER)
#: The fixed fields :func:`lockstep_key` reads besides the reference block.
KEY_FIELDS = tuple(sorted({*SHAPE_FIELDS, L.P_DT}))


def lane_shape(params: np.ndarray, law, reference: str, disturbances: tuple[str, ...]) -> LaneShape | None:
    """The :class:`LaneShape` of a lowered scenario, or None where the lockstep kernel does not apply.

    It applies to continuous control of the reduced plant with a compiled law that commands
    torques, no disturbance observer, and either the paper's RBF networks (input ``e``) or no
    estimator. The rest (sampled control, sensor noise, delay, the full plant, estimator inputs
    other than ``e``, ``kinematic_only``, ``nftsm_robust``, plain-Python laws, kinematic trackers
    other than eq (7)) runs on
    :func:`nftsm.kernel.rk4.rk4_robots_metrics`. ``law`` is the scenario's
    :class:`~nftsm.control.registry.Law`, ``reference`` and ``disturbances`` its kinds' names.
    """
    estimator = int(params[L.P_EST_KIND])
    paper_network = int(params[L.P_EST_INPUTS]) == 1 and int(params[L.P_EST_INPUT_0]) == L.INPUT_E
    if (params[L.P_PLANT_KIND] != L.PLANT_REDUCED or params[L.P_CONTROL_SAMPLED] != 0.0
            or params[L.P_IDEAL_VELOCITY] != 0.0 or params[L.P_OBSERVER_GAIN] != 0.0
            or params[L.P_TRACKER] != L.TRACKER_CLOSED_FORM
            or not law.compiled
            or not (estimator == L.EST_NONE or (estimator == L.EST_RBF and paper_network))):
        return None
    base = int(params[L.P_DISTURBANCE_OFFSET])
    blocks = tuple((name, base + int(params[base + j]), int(params[base + j + 1]) - int(params[base + j]))
                   for j, name in enumerate(disturbances))
    return LaneShape(
        law=law.name, law_offset=int(params[L.P_LAW_OFFSET]), law_length=int(params[L.P_LAW_LENGTH]),
        law_states=int(params[L.P_LAW_STATES]), nodes=int(params[L.P_NODES]), rbf=estimator == L.EST_RBF,
        kernel=int(params[L.P_KERNEL]), centres_offset=int(params[L.P_CENTRES_OFFSET]),
        fast=bool(params[L.P_MATH] == L.MATH_FAST), reference=reference, disturbances=blocks,
    )


def _reference_block(params: np.ndarray) -> np.ndarray:
    start = int(params[L.P_REFERENCE_OFFSET])
    return params[start:start + int(params[L.P_REFERENCE_LENGTH])]


def lockstep_key(params: np.ndarray, law, reference: str, disturbances: tuple[str, ...]) -> tuple | None:
    """Robots with equal keys can share a chunk: the :class:`LaneShape`, the time step and the
    reference (its kind and block, bit for bit). None: not lockstep."""
    shape = lane_shape(params, law, reference, disturbances)
    if shape is None:
        return None
    return shape, params[L.P_DT], _reference_block(params).tobytes()


def lockstep_keys(params: np.ndarray, law, reference: str, disturbances: tuple[str, ...]) -> list[tuple | None]:
    """:func:`lockstep_key` of each row of the 2-D ``params`` (one law and one set of kinds),
    computed once per distinct row of :data:`KEY_FIELDS` and reference block."""
    fixed = np.ascontiguousarray(params[:, KEY_FIELDS])
    memo: dict = {}
    keys = []
    header = len(disturbances) + 1  # the disturbance kinds' boundaries (a kind's block may vary in length)
    for row, blob in zip(params, fixed):
        base = int(row[L.P_DISTURBANCE_OFFSET])
        identity = blob.tobytes() + _reference_block(row).tobytes() + row[base:base + header].tobytes()
        if identity not in memo:
            memo[identity] = lockstep_key(row, law, reference, disturbances)
        keys.append(memo[identity])
    return keys
