"""The generated module of a lockstep shape: its lane loops, then the chunk driver of
:mod:`nftsm.kernel.lockstep.template`.

A lane loop is one loop over the :data:`~nftsm.jit.intrinsics.LANES` robots of a chunk whose
body is the closed loop of :func:`nftsm.kernel.closed_loop.control_law_with_trig` for one robot,
made of the same scalar functions (:func:`~nftsm.kernel.closed_loop.speed_errors`,
:func:`~nftsm.control.rbf.rbf_activation`, :func:`~nftsm.control.rbf.rbf_node`, the law's own
speed-loop function, :func:`~nftsm.kernel.closed_loop.commanded_torques`,
:func:`~nftsm.kernel.closed_loop.reduced_plant_rate_with_trig`, the disturbance kinds' torques),
which numba inlines. Nothing of the maths is written here. What makes LLVM vectorise the loop:

- it is innermost: the RBF's nodes are unrolled and the law is called directly, both fixed by
  the shape the module is generated for;
- its arrays carry LLVM's ``noalias`` (:class:`~nftsm.jit.intrinsics.NoAliasCompiler`), and its
  row offsets are constants: otherwise LLVM gives up on the run-time overlap checks of 20-odd
  streams;
- the law's array arguments are small arrays on the stack (:func:`~nftsm.jit.intrinsics.stack_vector`),
  which LLVM turns into registers once the law is inlined.

Blocks are flat ``(rows, LANES)`` arrays: row ``k`` of lane ``i`` is ``X[k * LANES + i]``. The
generated code writes each row as a named constant times ``LANES`` (``PT[L.P_K1 * LANES + i]``,
``S[(WEIGHTS + 2) * LANES + i]``), the constants of :mod:`nftsm.kernel.layout` or of the
module's header, so it reads like the one-by-one kernel it equals.
"""

from __future__ import annotations

import functools
from pathlib import Path

from nftsm.jit.codegen import cacheable, function_salt, generated_module
from nftsm.jit.compile import python_function
from nftsm.kernel import layout as L
from nftsm.kernel.lockstep.metrics import METRIC_RECORD
from nftsm.kernel.lockstep.shapes import LaneShape

# what the trace record of a lane holds: row L.S_<name> is the value of each signal
_TRACE_RECORD = {
    "t": "t", "x": "S[0 * LANES + i]", "y": "S[1 * LANES + i]", "theta": "theta", "x_r": "reference[0]",
    "y_r": "reference[1]", "theta_r": "reference[2]", "v_r": "reference[3]", "w_r": "reference[4]", "x_e": "x_e",
    "y_e": "y_e", "theta_e": "theta_e", "v": "v", "w": "w", "v_c": "v_c", "w_c": "w_c", "e1": "e1", "e2": "e2",
    "tau1": "tau1", "tau2": "tau2", "tau1_cmd": "tau1_cmd", "tau2_cmd": "tau2_cmd", "delta1": "delta1",
    "delta2": "delta2", "delta_hat1": "delta_hat1", "delta_hat2": "delta_hat2", "s1": "out[2]", "s2": "out[3]",
    "xi1": "xi1", "event": "event",
}

TEMPLATE = Path(__file__).with_name("template.py")
DRIVER_MARKER = "# --- the chunk driver"


def row(array: str, index: str | int) -> str:
    """Element of lane ``i`` in row ``index`` of the flat block ``array``: ``array[index * LANES + i]``."""
    index = str(index)
    return f"{array}[{f'({index})' if ' ' in index else index} * LANES + i]"


def _pt(field: str) -> str:
    return row("PT", f"L.P_{field}")


def _lane_body(shape: LaneShape, record: str | None) -> list[str]:
    """Lines of one lane loop: the closed loop of one robot at time ``t``, for lane ``i``.

    ``record`` is what the loop also writes into ``REC``: nothing (None), the
    :data:`~nftsm.kernel.lockstep.metrics.RECORD_ROWS` values the metrics need (``"metrics"``), or every signal of the
    one-by-one kernel's record, row ``L.S_<name>`` (``"trace"``: what
    :func:`~nftsm.kernel.closed_loop.control_law_with_trig` and
    :func:`~nftsm.kernel.closed_loop.record_disturbance` write, by the same functions)."""
    from nftsm.control.registry import get_law

    n = shape.nodes
    lines = [
        f"law_state = stack_vector({shape.law_states})",
        f"law_rate = stack_vector({shape.law_states})",
        f"law_settings = stack_vector({shape.law_length})",
        "out = stack_vector(4)",
        "for i in range(LANES):",
        f"    theta = {row('S', 2)}",
        "    sin_theta, cos_theta = mode_sincos(theta, FAST)",
        "    x_e, y_e, theta_e, v_c, w_c, v, w, e1, e2, v_c_rate, w_c_rate = speed_errors(",
        f"        {row('S', 0)}, {row('S', 1)}, theta, cos_theta, sin_theta, {row('S', 3)}, {row('S', 4)}, reference,",
        f"        {_pt('K1')}, {_pt('K2')}, {_pt('K3')}, {_pt('VC_RATE_EXACT')}, False, FAST)",
        "    delta_hat1 = 0.0",
        "    delta_hat2 = 0.0",
    ]
    if shape.rbf:
        lines.append(f"    width = {_pt('WIDTH')}")
        lines += [f"    h{j} = rbf_activation({'e1' if j < n else 'e2'}, {row('PT', f'CENTRES + {j}')}, width, KERNEL, FAST)"
                  for j in range(2 * n)]
        lines += [f"    gain1 = {_pt('GAIN1')}", f"    gain2 = {_pt('GAIN2')}"]
        lines += [f"    delta_hat1, {row('RATE', f'WEIGHTS + {j}')} = rbf_node(delta_hat1, {row('S', f'WEIGHTS + {j}')}, h{j}, e1, gain1)"
                  for j in range(n)]
        lines += [f"    delta_hat2, {row('RATE', f'WEIGHTS + {j}')} = rbf_node(delta_hat2, {row('S', f'WEIGHTS + {j}')}, h{j}, e2, gain2)"
                  for j in range(n, 2 * n)]
    else:
        lines += [f"    {row('RATE', f'WEIGHTS + {j}')} = 0.0" for j in range(2 * n)]
    lines += [f"    law_state[{k}] = {row('S', f'LAW_STATE + {k}')}" for k in range(shape.law_states)]
    lines += [f"    law_rate[{k}] = 0.0" for k in range(shape.law_states)]
    lines += [f"    law_settings[{k}] = {row('PT', f'LAW_SETTINGS + {k}')}" for k in range(shape.law_length)]
    lines += [
        "    event = LAW(t, e1, e2, law_state, law_settings, law_rate, out)",
        # the single run adds the disturbance observer's output, 0.0 when it is off: so here
        # (a -0.0 estimate becomes +0.0 in both)
        "    delta_hat1 += 0.0",
        "    delta_hat2 += 0.0",
        "    tau1_cmd, tau2_cmd, tau1, tau2 = commanded_torques(",
        "        v_c_rate + out[0], w_c_rate + out[1], delta_hat1, delta_hat2,",
        f"        {_pt('MODEL_R')}, {_pt('MODEL_WHEEL_RADIUS')}, {_pt('MODEL_MASS')}, {_pt('MODEL_INERTIA')},",
        f"        {_pt('TORQUE_LIMIT')})",
        f"    {', '.join(row('RATE', k) for k in range(5))} = reduced_plant_rate_with_trig(",
        f"        cos_theta, sin_theta, {row('S', 3)}, {row('S', 4)}, tau1, tau2, {row('TD', 0)}, {row('TD', 1)}, {row('TD', 2)},",
        f"        {_pt('R')}, {_pt('WHEEL_RADIUS')}, {_pt('MASS')}, {_pt('INERTIA')}, DISTURBED)",
        f"    {row('RATE', 'OBSERVER')} = 0.0",
        f"    {row('RATE', 'OBSERVER + 1')} = 0.0",
    ]
    if get_law(shape.law).anti_windup is not None:
        lines += [f"    law_rate[{k}] = held_integral_rate(law_rate[{k}], law_state[{k}], {_pt('ANTI_WINDUP')}, tau1_cmd, tau2_cmd, "
                  "tau1, tau2)" for k in range(2)]
    lines += [f"    {row('RATE', f'LAW_STATE + {k}')} = law_rate[{k}]" for k in range(shape.law_states)]
    lines.append("    EV[i] = event")
    if record == "metrics":
        lines += [f"    {row('REC', k)} = {name}" for k, name in enumerate(METRIC_RECORD)]
    elif record == "trace":
        lines += [
            f"    xi1 = kinematic_lyapunov(x_e, y_e, theta_e, {_pt('K2')})",
            "    delta1, delta2 = disturbance_acceleration(",
            f"        theta, {row('TD', 0)}, {row('TD', 1)}, {row('TD', 2)}, {_pt('MASS')}, {_pt('INERTIA')})",
        ]
        lines += [f"    {row('REC', f'L.S_{name.upper()}')} = {_TRACE_RECORD[name]}" for name in L.SIGNALS]  # every signal, or a KeyError
    return lines


def _disturbance_body(shape: LaneShape) -> list[str]:
    """Lines of ``disturbances``: each lane's sum of the disturbance kinds, in the registry's
    order (as :mod:`nftsm.kernel.kinds`' function of the one-by-one kernel sums them)."""
    lines = ["for i in range(LANES):", "    d1 = 0.0", "    d2 = 0.0", "    d3 = 0.0"]
    for j, (_, _, length) in enumerate(shape.disturbances):
        lines += [f"    x1, x2, x3 = TORQUE_{j}(t, lane_column(PT, DISTURBANCE_{j} * LANES + i, {length}), FAST)",
                  "    d1 += x1", "    d2 += x2", "    d3 += x3"]
    lines += [f"    {row('TD', 0)} = d1", f"    {row('TD', 1)} = d2", f"    {row('TD', 2)} = d3"]
    return lines


def _state_check_body(shape: LaneShape) -> list[str]:
    """Lines of ``state_check``: :func:`~nftsm.kernel.rk4.state_status` of every lane's state."""
    n = shape.state_length
    lines = [f"column = stack_vector({n})", "for i in range(LANES):"]
    lines += [f"    column[{k}] = {row('S', k)}" for k in range(n)]
    lines.append(f"    STATUS[i] = state_status(column, {_pt('STATE_BOUND')})")
    return lines


def _function(signature: str, lines: list[str]) -> str:
    return "@njit(**LANE_OPTIONS)\n" + signature + "\n" + "\n".join("    " + line for line in lines) + "\n"


def lane_source(shape: LaneShape) -> str:
    """Source of the lane loops of a shape: ``lanes`` (rates and events), ``lanes_record`` (also
    the record of :data:`~nftsm.kernel.lockstep.metrics.RECORD_ROWS`), ``lanes_trace`` (also the trace's record of
    ``N_SIGNALS`` rows), ``disturbances`` (the disturbance at a time) and ``state_check`` (each
    lane's state status)."""
    return "\n\n".join([
        _function("def lanes(t, reference, S, PT, TD, RATE, EV):", _lane_body(shape, None)),
        _function("def lanes_record(t, reference, S, PT, TD, RATE, EV, REC):", _lane_body(shape, "metrics")),
        _function("def lanes_trace(t, reference, S, PT, TD, RATE, EV, REC):", _lane_body(shape, "trace")),
        _function("def disturbances(t, PT, TD):", _disturbance_body(shape)),
        _function("def state_check(S, PT, STATUS):", _state_check_body(shape)),
    ])


_HEADER = """\
# Generated by nftsm.kernel.lockstep.codegen for the shape below: do not edit (a new file replaces it).
# {shape!r}
# The lane loops of the shape, then the chunk driver of nftsm/kernel/lockstep/template.py.
import numpy as np
from numba import njit

from nftsm.control.kinematic import kinematic_lyapunov
from nftsm.control.rbf import rbf_activation, rbf_node
from nftsm.control.registry import get_law
from nftsm.dynamics.disturbances import get_disturbance
from nftsm.dynamics.robot import disturbance_acceleration
from nftsm.jit.intrinsics import LANES, NoAliasCompiler, lane_column, stack_vector
from nftsm.jit.mathmode import inlined_twin, mode_sincos
from nftsm.kernel import layout as L
from nftsm.kernel.closed_loop import (
    commanded_torques,
    held_integral_rate,
    reduced_plant_rate_with_trig,
    reference_of,
    speed_errors,
)
from nftsm.kernel.kinds import reference_module
from nftsm.kernel.lockstep.metrics import RECORD_ROWS, metrics_update
from nftsm.kernel.lockstep.steps import stop_lane, trace_rows
from nftsm.kernel.online_metrics import RUN_SLOTS, run_finish, run_start
from nftsm.kernel.rk4 import STATUS_OK, STATUS_SINGULAR, state_status
from nftsm.kernel.rk4_method import rk4_stage, rk4_update

FAST = {fast!r}
KERNEL = {kernel!r}
DISTURBED = {disturbed!r}
# rows of a robot's state: the RBF weights, the disturbance observer's, the law's own
WEIGHTS = L.PLANT_DIM_REDUCED
OBSERVER = WEIGHTS + 2 * {nodes!r}
LAW_STATE = OBSERVER + L.OBSERVER_STATES
# rows of its parameters where the shape's blocks start: the RBF centres, the law's settings, each disturbance kind's
CENTRES = {centres!r}
LAW_SETTINGS = {law_offset!r}
{disturbance_offsets}
# the law as the kernel runs it in this maths mode, the kinematic loop and the disturbance kinds, inlined by
# numba: LLVM's inliner leaves them as calls under fast maths, and a call keeps the loop scalar
LAW = inlined_twin(get_law({law!r}).speed_loop, FAST)
speed_errors = inlined_twin(speed_errors)
state_status = inlined_twin(state_status)
{torques}
REFERENCE = reference_module({reference!r}).reference
LANE_OPTIONS = dict(cache=True, error_model="numpy", _nrt=False, pipeline_class=NoAliasCompiler)


"""


def driver_source() -> str:
    """The chunk driver: the text of :mod:`nftsm.kernel.lockstep.template` from its driver marker on."""
    text = TEMPLATE.read_text()
    return text[text.index("\n" + DRIVER_MARKER) + 1:]  # the line that starts with the marker


def module_source(shape: LaneShape) -> str:
    """Source of the generated module of a shape: its header, its lane loops and the chunk driver."""
    header = _HEADER.format(
        shape=shape, law=shape.law, fast=bool(shape.fast), kernel=int(shape.kernel), disturbed=shape.disturbed,
        nodes=shape.nodes, centres=shape.centres_offset, law_offset=shape.law_offset, reference=shape.reference,
        disturbance_offsets="\n".join(f"DISTURBANCE_{j} = {offset!r}  # {name}"
                                      for j, (name, offset, _) in enumerate(shape.disturbances)),
        torques="\n".join(f"TORQUE_{j} = inlined_twin(get_disturbance({name!r}).torque)"
                          for j, (name, _, _) in enumerate(shape.disturbances)),
    )
    return header + lane_source(shape) + "\n\n" + driver_source()


@functools.cache
def kernel_module(shape: LaneShape):
    """The generated, compiled module of a shape (written and imported once per process).

    Its file name is a digest of its source, of every source file of the package and of the
    code of the law and the kinds, so an edit of any of them gives a new module (and a fresh
    compile) instead of a stale cache. The file is written atomically; concurrent processes
    write the same bytes.
    """
    from nftsm.control.registry import get_law
    from nftsm.dynamics.disturbances import get_disturbance
    from nftsm.dynamics.references import get_reference

    functions = [python_function(get_law(shape.law).speed_loop), python_function(get_reference(shape.reference).sample),
                 *(python_function(get_disturbance(name).torque) for name, _, _ in shape.disturbances)]
    return generated_module("lanes", module_source(shape), "".join(function_salt(f) for f in functions),
                            cache=all(cacheable(f) for f in functions))
