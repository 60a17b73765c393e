"""The scenario's :class:`~nftsm.Controller` as C-ABI functions in an LLVM module, from the kernel's own compiled functions.

Three numba ``cfunc`` entries (four for a sensed scenario) are compiled around :func:`nftsm.kernel.component.controller_step`
(no equation is copied): ``step`` wraps the caller's memory as arrays (``numba.carray``) and
calls it with the scenario's functions (its speed-loop law and reference kind,
:func:`nftsm.kernel.kinds.loop_functions`) given as numba dispatchers (so they are linked in and
inlined, not called through pointers) and the scenario's parameter vector as a global
constant array (numba freezes a global array into the module, and LLVM folds the branches
the scenario does not take); ``init`` copies the state of :meth:`Controller.reset` into the
caller's memory; ``singular`` reads the law's event flag of the last step. For a sensed
scenario (``sensor.kind`` other than ``"ideal"``), ``step_measured`` takes the raw measurement
(:data:`nftsm.sensing.sensors.RAW_FIELDS`) and runs
:func:`nftsm.sensing.estimation.estimation_update`, with the observer kind's compiled update
linked in and the estimation's block a global constant array, then ``controller_step`` on its
estimate: what :meth:`Controller.step_measured <nftsm.Controller.step_measured>` runs.

In single precision (``precision="single"``) the same entries are compiled from the
single-precision versions of the same functions (:func:`nftsm.jit.precision.single_precision`:
float32 throughout, or the compile fails), on float32 memory, arguments and parameters.

The caller's memory (``nftsm_controller``) is ``struct_values`` values of the precision's type:
the controller's work array (:func:`nftsm.kernel.component.work_layout`: memory, state, rate,
signals), padded to an even length, then the delay queue (``DELAY_SAMPLES + 1`` rows of 2),
then, for a sensed scenario, the estimation's state (:data:`nftsm.sensing.estimation.STATE_FIELDS`).
Nothing else is kept anywhere: no global mutable state, no heap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from nftsm.errors import ScenarioError
from nftsm.kernel import layout as L
from nftsm.kernel.component import OUTPUT_CODES, work_layout
from nftsm.kernel.lowering import build_parameters, initial_state
from nftsm.scenario.schema import Scenario
from nftsm.sensing.estimation import Estimation

STEP = "nftsm_controller_step"
INIT = "nftsm_controller_init"
SINGULAR = "nftsm_controller_singular"
SIZE = "nftsm_controller_size"
STEP_MEASURED = "nftsm_controller_step_measured"
ENTRIES = (STEP, INIT, SINGULAR)
"""The entries of every export; a sensed scenario's adds :data:`STEP_MEASURED`."""
PRECISIONS = ("double", "single")
C_TYPES = {"double": "double", "single": "float"}
VALUE_BYTES = {"double": 8, "single": 4}
DTYPES = {"double": np.float64, "single": np.float32}
NUMBA_TYPES = {"double": numba.float64, "single": numba.float32}


@dataclass(frozen=True)
class CompiledController:
    """The compiled entries of one scenario's controller and the layout of its memory.

    Attributes
    ----------
    ir : str
        LLVM IR of one module holding the three entries (named ``nftsm_controller_*``) and
        everything they call, the rest internal.
    struct_values : int
        Values (doubles, or floats in single precision) of the caller's ``nftsm_controller`` memory.
    work_length, queue_rows : int
        Length of the work array and rows of the delay queue inside it.
    scenario_name : str
        The scenario's name.
    output : str
        ``"torque"`` or ``"velocity"``.
    precision : str
        ``"double"`` or ``"single"``.
    entries : tuple of str
        The entries defined: :data:`ENTRIES`, and :data:`STEP_MEASURED` for a sensed scenario.
    estimation_values : int
        Values of the estimation's state at the end of the memory (0 unless sensed).
    """

    ir: str
    struct_values: int
    work_length: int
    queue_rows: int
    scenario_name: str
    output: str
    precision: str = "double"
    entries: tuple[str, ...] = ENTRIES
    estimation_values: int = 0

    @property
    def sensed(self) -> bool:
        """Whether the object takes raw measurements (``nftsm_controller_step_measured``)."""
        return STEP_MEASURED in self.entries

    @property
    def c_type(self) -> str:
        """The C type of the entries' real numbers: ``double`` or ``float``."""
        return C_TYPES[self.precision]

    @property
    def struct_bytes(self) -> int:
        """Bytes of the caller's ``nftsm_controller`` memory."""
        return VALUE_BYTES[self.precision] * self.struct_values


def check_exportable(scenario: Scenario, precision: str = "double") -> None:
    """Refuse what the C controller cannot do the same as :class:`~nftsm.Controller`.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    precision : str
        ``"double"`` or ``"single"``.

    Raises
    ------
    ScenarioError
        Sensor noise (``sensor.*`` standard deviations > 0): the Python controller draws it from
        numba's Mersenne-Twister generator, whose state lives in the Python runtime; the
        embedded controller reads a real sensor, which has its own noise. A law that is
        plain Python (not numba-compiled) cannot be compiled into C. A kinematic tracker other than
        eq (7) (it searches the reference and may allocate). A sensed scenario in single precision:
        its estimation (odometry summed over a run, the observers) is exported in double only.
    """
    if scenario.sensor.enabled:
        raise ScenarioError(
            "export-controller: the scenario has sensor noise (sensor.pose_std / sensor.speed_std > 0); the C controller "
            "reads a real sensor and draws no noise of its own. Export the scenario without it "
            "(e.g. --set sensor.pose_std=[0,0,0] --set sensor.speed_std=[0,0])"
        )
    tracker = scenario.kinematic.tracker
    if not tracker.closed_form_rate:
        raise ScenarioError(
            f"export-controller: the kinematic tracker {tracker.name!r} is exported only by the Python Controller; the C "
            "controller carries the back-stepping law of eq (7) (kinematic.kind='backstepping')"
        )
    law = scenario.controller.law
    if not law.compiled:
        raise ScenarioError(
            f"export-controller: the law {law.name!r} is plain Python (a ctypes callback), which cannot be compiled into C; "
            "register it as a numba @njit function"
        )
    if scenario.sensor.sensed and precision != "double":
        raise ScenarioError(
            f"export-controller: precision={precision!r} with sensor.kind={list(scenario.sensor.kinds)!r}: the estimation "
            "of a sensed scenario (odometry, observer) is exported in double precision only; export it with "
            "--precision double, or with sensor.kind='ideal' (then step takes the pose and speeds) in single"
        )


@dataclass(frozen=True)
class _Memory:
    """Layout of a controller's memory: the work array, padded to an even length, then the delay queue."""

    params: np.ndarray
    initial: np.ndarray  # Controller.reset: work zero but the controller's state, queue empty, estimation reset
    work_length: int
    queue_rows: int
    event_index: int
    estimation: Estimation | None = None

    @property
    def total(self) -> int:
        return self.initial.shape[0]

    @property
    def queue_start(self) -> int:
        """First row of the queue in the memory seen as rows of 2."""
        return (self.work_length + self.work_length % 2) // 2

    @property
    def estimation_start(self) -> int:
        """First value of the estimation's state (the end of the queue)."""
        return 2 * (self.queue_start + self.queue_rows)


def _memory(scenario: Scenario) -> _Memory:
    from nftsm.simulation.component import estimation_of

    params = build_parameters(scenario)
    dim = L.plant_dim(int(params[L.P_PLANT_KIND]))
    controller_initial = initial_state(scenario, params)[dim:]
    state, _, signals, work_length = work_layout(controller_initial.shape[0])
    queue_rows = scenario.simulation.delay_samples + 1
    estimation = estimation_of(scenario) if scenario.sensor.sensed else None
    estimation_initial = estimation.initial_state() if estimation is not None else np.zeros(0)
    initial = np.zeros(work_length + work_length % 2 + 2 * queue_rows + estimation_initial.shape[0])
    initial[state] = controller_initial
    initial[initial.shape[0] - estimation_initial.shape[0]:] = estimation_initial
    return _Memory(params, initial, work_length, queue_rows, signals.start + L.S_EVENT, estimation)


def _checked_step(scenario: Scenario, output: str, precision: str):
    """The run's functions ``(law, reference, disturbance, tracker)`` (numba functions, compiled into the
    entries and inlined: :func:`nftsm.kernel.kinds.loop_functions`) and
    :func:`~nftsm.kernel.component.controller_step`, in ``precision``, after the checks."""
    from nftsm.jit.precision import single_precision
    from nftsm.kernel.component import controller_step
    from nftsm.kernel.kinds import loop_functions

    if output not in OUTPUT_CODES:
        raise ScenarioError(f"export-controller: output must be one of {', '.join(OUTPUT_CODES)}; got {output!r}")
    if precision not in PRECISIONS:
        raise ScenarioError(f"export-controller: precision must be one of {', '.join(PRECISIONS)}; got {precision!r}")
    check_exportable(scenario, precision)
    law, reference, disturbance, tracker = loop_functions(scenario)
    if precision == "single":  # libm's float functions in both modes (nftsm.jit.mathmode)
        functions = (single_precision(scenario.controller.law.speed_loop), single_precision(reference), single_precision(disturbance),
                     single_precision(tracker))
        return functions, single_precision(controller_step)
    return (law, reference, disturbance, tracker), controller_step


def in_process_controller(scenario: Scenario, output: str = "torque", precision: str = "double"):
    """The exported controller's ``step`` run in this process: ``step(t, pose, speeds) -> (c1, c2)``.

    The same compiled function graph as :func:`compile_controller`'s ``step`` entry, on the
    same memory layout, but with the parameters an ordinary array (not constants folded into
    the code) and called from Python. A check of the C object (they must agree bit for bit)
    and, in single precision, the way to measure a float32 controller in a Python loop.
    """
    kinds, step_function = _checked_step(scenario, output, precision)
    layout = _memory(scenario)
    dtype = DTYPES[precision]
    params = layout.params.astype(dtype)
    memory = layout.initial.astype(dtype)
    work = memory[:layout.work_length]
    queue = memory.reshape(-1, 2)[layout.queue_start:layout.queue_start + layout.queue_rows]
    code = OUTPUT_CODES[output]

    def step(t, pose, speeds):
        x, y, theta = (dtype(value) for value in pose)
        v, w = (dtype(value) for value in speeds)
        out1, out2, _ = step_function(kinds, dtype(t), x, y, theta, v, w, params, work, queue, code)
        return out1, out2

    return step


def compile_controller(scenario: Scenario, output: str = "torque", precision: str = "double") -> CompiledController:
    """Compile the C-ABI entries of a scenario's controller (numba, host LLVM IR).

    Parameters
    ----------
    scenario : Scenario
        The scenario; its sampled controller is what is exported (``simulation.sample_time``).
    output : str
        ``"torque"`` or ``"velocity"`` (see :class:`~nftsm.Controller`).
    precision : str
        ``"double"`` (float64, bit-identical to :class:`~nftsm.Controller`) or ``"single"``
        (float32 throughout: :func:`nftsm.jit.precision.single_precision`).

    Returns
    -------
    CompiledController

    Raises
    ------
    ScenarioError
        A scenario :func:`check_exportable` refuses, or a bad ``output`` or ``precision``.
    """
    from numba import carray, cfunc, intc, types

    kinds, step_function = _checked_step(scenario, output, precision)
    layout = _memory(scenario)
    real = NUMBA_TYPES[precision]
    total = layout.total
    work_length = layout.work_length
    rows = total // 2
    queue_start = layout.queue_start
    queue_end = queue_start + layout.queue_rows
    event_index = layout.event_index
    code = OUTPUT_CODES[output]
    # numba freezes these arrays of the closure into the module as constants
    PARAMS = layout.params.astype(DTYPES[precision])
    INITIAL = layout.initial.astype(DTYPES[precision])

    real_p = types.CPointer(real)

    def step(memory, t, pose, speeds, command):
        work = carray(memory, (total,))[:work_length]
        queue = carray(memory, (rows, 2))[queue_start:queue_end]
        p = carray(pose, (3,))
        s = carray(speeds, (2,))
        out = carray(command, (2,))
        out1, out2, _ = step_function(kinds, t, p[0], p[1], p[2], s[0], s[1], PARAMS, work, queue, code)
        out[0] = out1
        out[1] = out2

    def init(memory):
        whole = carray(memory, (total,))
        for i in range(total):
            whole[i] = INITIAL[i]

    def singular(memory):
        return intc(carray(memory, (total,))[event_index] != 0.0)

    options = {"nopython": True, "error_model": "numpy", "no_cpython_wrapper": True}
    entries = [
        (cfunc(types.void(real_p, real, real_p, real_p, real_p), **options)(step), STEP),
        (cfunc(types.void(real_p), **options)(init), INIT),
        (cfunc(intc(real_p), **options)(singular), SINGULAR),
    ]
    if layout.estimation is not None:
        entries.append((cfunc(intc(real_p, real, real_p, real_p), **options)(_step_measured(layout, kinds, step_function, code, PARAMS)),
                        STEP_MEASURED))
    ir = _link(entries, C_TYPES[precision])
    estimation_values = total - layout.estimation_start
    return CompiledController(ir, total, work_length, layout.queue_rows, scenario.name, output, precision,
                              tuple(name for _, name in entries), estimation_values)


def _step_measured(layout: _Memory, kinds, step_function, code: int, PARAMS: np.ndarray):
    """The Python function of the ``step_measured`` entry: :func:`nftsm.sensing.estimation.estimation_update`
    on the raw measurement with the observer kind's update (inlined), then the controller's step on the
    estimate, as :meth:`Controller.step_measured <nftsm.Controller.step_measured>`; it returns the
    estimation's status (0: the sample was taken; otherwise nothing changed and ``command`` is not written)."""
    from numba import carray, intc

    from nftsm.sensing import estimation as E
    from nftsm.sensing.sensors import RAW_FIELDS

    total, work_length = layout.total, layout.work_length
    rows = total // 2
    queue_start = layout.queue_start
    queue_end = queue_start + layout.queue_rows
    start = layout.estimation_start
    raw_size = len(RAW_FIELDS)
    update = layout.estimation.observer.update
    estimation_update = E.estimation_update
    S_X, S_Y, S_THETA, S_V, S_W = E.S_X, E.S_Y, E.S_THETA, E.S_V, E.S_W
    BLOCK = layout.estimation.block.copy()  # a constant of the module, as PARAMS

    def step_measured(memory, t, raw, command):
        whole = carray(memory, (total,))
        estimation = whole[start:]
        status = estimation_update(update, t, carray(raw, (raw_size,)), BLOCK, estimation)
        if status != 0:
            return intc(status)
        work = whole[:work_length]
        queue = carray(memory, (rows, 2))[queue_start:queue_end]
        out1, out2, _ = step_function(kinds, t, estimation[S_X], estimation[S_Y], estimation[S_THETA], estimation[S_V],
                                      estimation[S_W], PARAMS, work, queue, code)
        out = carray(command, (2,))
        out[0] = out1
        out[1] = out2
        return intc(0)

    return step_measured


_VOID_WRAPPERS = {
    # numba's C wrapper of a void cfunc returns a (null) pointer: a real void entry calls it
    STEP: "ptr %c, {real} %t, ptr %pose, ptr %speeds, ptr %command",
    INIT: "ptr %c",
}


def _link(entries, real: str) -> str:
    """One module of the entries' libraries, the entries renamed, everything else internal."""
    import llvmlite.binding as llvm

    module = None
    wrappers = []
    exported = set()
    for entry, name in entries:
        part = llvm.parse_assembly(entry._library.get_llvm_str())
        if name in _VOID_WRAPPERS:
            parameters = arguments = _VOID_WRAPPERS[name].format(real=real)
            part.get_function(entry.native_name).name = f"{name}_numba"
            wrappers.append(f"define void @{name}({parameters}) {{\n  %r = call ptr @{name}_numba({arguments})\n  ret void\n}}\n")
            exported.add(f"{name}_numba")
        else:
            part.get_function(entry.native_name).name = name
            exported.add(name)
        if module is None:
            module = part
        else:
            module.link_in(part)
    for function in module.functions:  # the wrappers made below are the only external definitions
        if not function.is_declaration:
            function.linkage = "external" if function.name in exported else "internal"
    for variable in module.global_variables:
        if not variable.is_declaration:
            variable.linkage = "internal"
    return str(module) + "\n" + "\n".join(wrappers)  # retarget makes the numba wrappers internal
