"""``nftsm export-controller``: a scenario's :class:`~nftsm.Controller` as a C header and an object file.

:func:`export_controller` writes into a folder:

* ``nftsm_controller.h`` - the C99 header (usable from C++), the scenario's sizes as macros;
* ``nftsm_controller.o`` - the object for the target (ELF), defining only the documented
  ``nftsm_controller_*`` symbols;
* ``README`` - the scenario, the target, the build line and the symbols the object needs.

See ``docs/embedded.md``.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from nftsm.embedded.compile import PRECISIONS, SIZE, CompiledController, compile_controller
from nftsm.embedded.targets import Target, emit_object, get_target, retarget
from nftsm.errors import ScenarioError
from nftsm.scenario.schema import Scenario

HEADER = "nftsm_controller.h"
OBJECT = "nftsm_controller.o"
README = "README"


@dataclass
class Export:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    directory : Path
        The output folder.
    header, object, readme : Path
        The files.
    target : Target
        The target.
    struct_bytes : int
        ``NFTSM_CONTROLLER_SIZE``.
    object_bytes : int
        Size of the object file.
    undefined : list of str
        Symbols the object needs from the C library, libm or the compiler's runtime.
    """

    directory: Path
    header: Path
    object: Path
    readme: Path
    target: Target
    struct_bytes: int
    object_bytes: int
    undefined: list[str] = field(default_factory=list)


def header_text(compiled: CompiledController, scenario: Scenario, target: Target) -> str:
    """The C header of an exported controller."""
    sim = scenario.simulation
    real = compiled.c_type
    return f"""/* nftsm_controller.h - the sampled controller of the nftsm scenario "{scenario.name}",
 * exported by `nftsm export-controller` for the target {target.name} ({target.triple}),
 * in {compiled.precision} precision ({real}).
 * Output: {compiled.output} ({'wheel torques tau1, tau2 in N m' if compiled.output == 'torque' else 'kinematic speeds v_c (m/s), w_c (rad/s)'}).
 * Call nftsm_controller_step once every NFTSM_SAMPLE_TIME seconds.
 *
 * No heap, no global mutable state: everything lives in the caller's nftsm_controller memory,
 * so several controllers can run side by side and step may be called from an interrupt.
 * step and init are not reentrant on the same controller.
 */
#ifndef NFTSM_CONTROLLER_H
#define NFTSM_CONTROLLER_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {{
#endif

#define NFTSM_CONTROLLER_SIZE {compiled.struct_bytes}u     /* bytes of an nftsm_controller (8-byte aligned) */
#define NFTSM_SAMPLE_TIME {sim.sample_time!r}     /* s: the controller's period */
#define NFTSM_DELAY_SAMPLES {sim.delay_samples}
#define NFTSM_SINGLE_PRECISION {int(compiled.precision == "single")}
typedef {real} nftsm_real;   /* the controller's real numbers */

typedef struct nftsm_controller nftsm_controller;   /* opaque */

/* Static storage for one controller, correctly aligned:
 *   static nftsm_controller_storage storage;
 *   nftsm_controller *c = (nftsm_controller *)&storage;                                     */
typedef union nftsm_controller_storage {{
    double align_;
    unsigned char bytes[NFTSM_CONTROLLER_SIZE];
}} nftsm_controller_storage;

/* Bytes to allocate for one controller (NFTSM_CONTROLLER_SIZE). */
size_t nftsm_controller_size(void);

/* The scenario's parameters are in the object (read-only); init resets the state to t = 0
 * (Controller.reset): initial estimator and observer state, empty delay queue, zero input. */
void nftsm_controller_init(nftsm_controller *c);

/* One sample at time t (s): measured pose (x, y, theta: m, m, rad, theta unwrapped) and
 * speeds (v, w: m/s, rad/s) in, command out - what nftsm.Controller.step returns. */
void nftsm_controller_step(nftsm_controller *c, {real} t, const {real} pose[3],
                           const {real} speeds[2], {real} command[2]);

/* Nonzero when the last step met the law's singularity (nftsm.errors.SingularControl in Python). */
int nftsm_controller_singular(const nftsm_controller *c);
{sensed_text(compiled, scenario)}
#ifdef __cplusplus
}}
#endif

#endif /* NFTSM_CONTROLLER_H */
"""


RAW_COMMENTS = {
    "ticks_1": "encoder count of the wheel of tau1 (a whole number, as a double)",
    "ticks_2": "encoder count of the wheel of tau2",
    "gyro": "the yaw rate the gyro reads (rad/s)",
    "x": "an external pose fix: x (m)",
    "y": "y (m)",
    "theta": "theta (rad, any multiple of 2 pi: unwrapped near the estimate)",
    "pose_stamp": "the time the fix describes (s, on the clock of t)",
}
"""What each entry of the raw measurement is, for the header (:data:`nftsm.sensing.sensors.RAW_FIELDS`)."""


STATUS_TEXT = {
    0: "the sample was taken",
    1: "a reading's time (t, or pose_stamp without encoders) not later than the previous reading's",
    2: "t is not finite",
    3: "a fix with a pose_stamp that is not finite",
}
"""What each status of ``nftsm_controller_step_measured`` means (:data:`nftsm.sensing.estimation.STATUS_NAMES`)."""


def sensed_text(compiled: CompiledController, scenario: Scenario) -> str:
    """The header's part for the raw measurement: ``NFTSM_SENSED``, and for a sensed scenario the raw
    layout, the statuses and ``nftsm_controller_step_measured``."""
    if not compiled.sensed:
        return "\n#define NFTSM_SENSED 0   /* sensor.kind = 'ideal': step takes the pose and speeds */\n"
    from nftsm.sensing.estimation import STATUS_NAMES
    from nftsm.sensing.sensors import RAW_FIELDS, SENSORS

    read = sorted({index for name in scenario.sensor.kinds for index in SENSORS.get(name).writes})
    width = max(len(name) for name in RAW_FIELDS) + len("#define NFTSM_RAW_ ") + 3
    layout = "\n".join(f"{f'#define NFTSM_RAW_{name.upper()} {i}':<{width}} /* {RAW_COMMENTS.get(name, name)} */"
                       for i, name in enumerate(RAW_FIELDS))
    statuses = "\n".join(f"#define NFTSM_STATUS_{STATUS_NAMES[code]} {code}   /* {STATUS_TEXT[code]} */" for code in sorted(STATUS_NAMES))
    return f"""
/* The raw measurement of a sensed scenario: sensor.kind = {list(scenario.sensor.kinds)!r},
 * observer.kind = {scenario.observer.kind!r}. NFTSM_RAW_SIZE doubles, NAN (<math.h>) where nothing
 * was read this sample. This scenario reads {', '.join(RAW_FIELDS[i] for i in read)}; the other entries are ignored. */
#define NFTSM_SENSED 1
#define NFTSM_RAW_SIZE {len(RAW_FIELDS)}
{layout}
#define NFTSM_ESTIMATION_VALUES {compiled.estimation_values}   /* doubles of the estimation's state, at the end of the memory */

/* One sample at time t (s) from the raw measurement: the estimation (odometry from the ticks, the
 * observer, the gyro, latency-corrected fixes) and then step on its pose and speeds - what
 * nftsm.Controller.step_measured returns. Returns 0 (NFTSM_STATUS_OK) when the sample was taken;
 * otherwise a status below, with the controller unchanged and command not written. */
int nftsm_controller_step_measured(nftsm_controller *c, double t, const double raw[NFTSM_RAW_SIZE],
                                   double command[2]);
{statuses}
"""


def readme_text(scenario: Scenario, target: Target, compiled: CompiledController, object_bytes: int, undefined: list[str]) -> str:
    """The README written beside the object."""
    flags = " ".join(target.cflags)
    link = "-lm" if target.name in ("host", "aarch64") else "--specs=nosys.specs -lm   (or your startup files and linker script)"
    return f"""nftsm controller: scenario "{scenario.name}", output {compiled.output}, target {target.name}, {compiled.precision} precision
{target.description}
LLVM triple {target.triple}, cpu {target.cpu}, features "{target.features}".

Files
  {HEADER}   the C99 header (usable from C++)
  {OBJECT}   the controller ({object_bytes} bytes of ELF object), defining only
                        {', '.join(sorted((*compiled.entries, SIZE)))}

Build
  {target.gcc} {flags + ' ' if flags else ''}-O2 -c your_loop.c
  {target.gcc} {flags + ' ' if flags else ''}your_loop.o {OBJECT} {link}

The object needs these symbols from the C library, libm or the compiler's runtime (libgcc):
  {' '.join(undefined) or '(none)'}

Memory: one controller is NFTSM_CONTROLLER_SIZE = {compiled.struct_bytes} bytes of the caller's memory
(8-byte aligned); the scenario's parameters are read-only data in the object.
Call nftsm_controller_init once, then {'nftsm_controller_step_measured (raw measurements) or ' if compiled.sensed else ''}nftsm_controller_step every {scenario.simulation.sample_time!r} s.
See docs/embedded.md of nftsm.
"""


def undefined_symbols(path: Path) -> list[str]:
    """Undefined symbols of an ELF object (binutils ``nm``; empty when ``nm`` is absent)."""
    try:
        listing = subprocess.run(["nm", "-u", str(path)], capture_output=True, text=True, check=True).stdout
        return sorted(line.split()[-1] for line in listing.splitlines() if line.strip())
    except (OSError, subprocess.CalledProcessError):
        return []


def export_controller(
    scenario: Scenario, target: str, out: Path, precision: str = "double", output: str = "torque",
    compiled: CompiledController | None = None,
) -> Export:
    """Write the scenario's controller for ``target`` into ``out``.

    Parameters
    ----------
    scenario : Scenario
        The scenario (no sensor noise; see :func:`nftsm.embedded.compile.check_exportable`).
    target : str
        A name of :data:`nftsm.embedded.targets.TARGETS`.
    out : Path
        Output folder (created).
    precision : str
        ``"double"`` or ``"single"`` (the same functions compiled on float32, see
        :mod:`nftsm.jit.precision` and docs/embedded.md).
    output : str
        ``"torque"`` or ``"velocity"``.
    compiled : CompiledController, optional
        This scenario's :func:`~nftsm.embedded.compile.compile_controller` (for ``output``
        and ``precision``), to write several targets from one compilation.

    Returns
    -------
    Export

    Raises
    ------
    ScenarioError
        A scenario that cannot be exported, an unknown target or precision.
    """
    chosen = get_target(target)
    if precision not in PRECISIONS:
        raise ScenarioError(f"export-controller: precision must be one of {', '.join(PRECISIONS)}; got {precision!r}")
    compiled = compiled or compile_controller(scenario, output, precision)
    if (compiled.output, compiled.precision) != (output, precision):
        raise ScenarioError(
            f"export-controller: the compiled controller given is {compiled.output}/{compiled.precision}, "
            f"not the {output}/{precision} asked"
        )
    ir = retarget(compiled.ir, chosen, compiled.struct_bytes)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    obj = out / OBJECT
    obj.write_bytes(emit_object(ir, chosen))
    undefined = undefined_symbols(obj)
    header = out / HEADER
    header.write_text(header_text(compiled, scenario, chosen))
    readme = out / README
    readme.write_text(readme_text(scenario, chosen, compiled, obj.stat().st_size, undefined))
    return Export(out, header, obj, readme, chosen, compiled.struct_bytes, obj.stat().st_size, undefined)
