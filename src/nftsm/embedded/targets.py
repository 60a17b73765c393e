"""LLVM targets of the embedded controller and the lowering of its module to an object file for each.

numba optimises for the host; the module is re-targeted here: its triple and data layout are
the target's, host-specific function attributes (``target-cpu``, ``target-features``) are
dropped, and it is optimised again (``O2``) and emitted by llvmlite's target machine for the
target CPU. Floating-point contraction is off (LLVM's default for IR without ``contract``
flags, which numba does not emit), so a target computes the same IEEE operations as the host.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from nftsm.embedded.compile import ENTRIES, SIZE, STEP_MEASURED
from nftsm.errors import ScenarioError

PUBLIC = (*ENTRIES, SIZE)
"""The symbols an exported object defines; a sensed scenario's defines :data:`PUBLIC_SENSED`."""
PUBLIC_SENSED = (*PUBLIC, STEP_MEASURED)
"""The symbols the object of a sensed scenario defines (``nftsm_controller_step_measured`` too)."""


@dataclass(frozen=True)
class Target:
    """One target of ``export-controller``.

    Attributes
    ----------
    name : str
        ``--target`` name.
    triple, cpu, features : str
        LLVM target triple, CPU and feature string.
    pointer_bits : int
        Width of ``size_t``.
    gcc : str
        The C compiler of the target's toolchain (for the README and the tests).
    cflags : tuple of str
        Flags a C caller is compiled with so its ABI matches the object's.
    description : str
        One line for the README.
    """

    name: str
    triple: str
    cpu: str
    features: str
    pointer_bits: int
    gcc: str
    cflags: tuple[str, ...]
    description: str


TARGETS = {
    "host": Target("host", "x86_64-unknown-linux-gnu", "x86-64", "", 64, "gcc", (), "x86-64 Linux (any x86-64 CPU)"),
    "aarch64": Target("aarch64", "aarch64-unknown-linux-gnu", "generic", "+neon", 64, "aarch64-linux-gnu-gcc", (),
                      "64-bit ARM Linux (Raspberry Pi 3/4/5, Jetson, most ROS 2 robot computers)"),
}
_CORTEX = {
    # name: (cpu, hard-float features, gcc -mcpu/-mfpu, description)
    "cortex-m4": ("cortex-m4", "+vfp4d16sp,+thumb2", ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16"),
                  "Cortex-M4F (single-precision FPU: double arithmetic is done by the compiler's soft-float routines)"),
    "cortex-m7": ("cortex-m7", "+fp-armv8d16,+thumb2", ("-mcpu=cortex-m7", "-mfpu=fpv5-d16"),
                  "Cortex-M7 with the double-precision FPU (fpv5-d16)"),
}
for _name, (_cpu, _features, _flags, _text) in _CORTEX.items():
    TARGETS[_name] = Target(_name, "thumbv7em-unknown-none-eabihf", _cpu, _features, 32, "arm-none-eabi-gcc",
                            (*_flags, "-mthumb", "-mfloat-abi=hard"), _text + ", hard-float ABI")
    TARGETS[_name + "-soft"] = Target(_name + "-soft", "thumbv7em-unknown-none-eabi", _cpu, "+soft-float,-fpregs,+thumb2", 32,
                                      "arm-none-eabi-gcc", (_flags[0], "-mthumb", "-mfloat-abi=soft"),
                                      _text.split(" (")[0] + ", soft-float ABI (FPU not used)")


def get_target(name: str) -> Target:
    """The target called ``name``.

    Raises
    ------
    ScenarioError
        An unknown name.
    """
    try:
        return TARGETS[name]
    except KeyError:
        raise ScenarioError(f"export-controller: unknown target {name!r}; targets are {', '.join(TARGETS)}") from None


_HOST_ATTRIBUTES = re.compile(r'\s*"target-(?:cpu|features)"="[^"]*"')
_FROZEN_ARRAY = re.compile(r'^(@"?\.const\.array\.data[^ ]* = internal) constant ', re.MULTILINE)


def _initialize():
    import llvmlite.binding as llvm

    llvm.initialize_all_targets()
    llvm.initialize_all_asmprinters()


def retarget(ir: str, target: Target, size_bytes: int) -> str:
    """The module's IR for ``target``, with ``nftsm_controller_size`` (``size_t``) added, optimised.

    Returns
    -------
    str
        Optimised LLVM IR for the target.
    """
    import llvmlite.binding as llvm

    _initialize()
    machine = _machine(target)
    text = _HOST_ATTRIBUTES.sub("", ir)
    # the arrays numba froze into each entry (the parameters, the estimation's block) are read only and
    # never compared by address: unnamed_addr lets the constant merge make the entries' copies one, so
    # that LLVM sees one constant at every call of a function the entries share, and folds it in
    text = _FROZEN_ARRAY.sub(r"\1 unnamed_addr constant ", text)
    text = re.sub(r'^target (?:triple|datalayout) = "[^"]*"\n', "", text, flags=re.MULTILINE)
    size_type = f"i{target.pointer_bits}"
    text += f"\ndefine {size_type} @nftsm_controller_size() {{\n  ret {size_type} {size_bytes}\n}}\n"
    module = llvm.parse_assembly(text)
    hidden = 0
    for function in module.functions:  # everything but the entries: internal, under a short local name
        if not function.is_declaration and function.name not in PUBLIC_SENSED:
            function.linkage = "internal"
            function.name = f"nftsm_internal_{hidden}"
            hidden += 1
    module.triple = target.triple
    module.data_layout = str(machine.target_data)
    module.verify()
    tuning = llvm.create_pipeline_tuning_options(speed_level=2)
    builder = llvm.create_pass_builder(machine, tuning)
    merge = llvm.create_new_module_pass_manager()  # each entry's copy of the parameters made one constant
    merge.add_constant_merge_pass()
    merge.run(module, builder)
    passes = builder.getModulePassManager()
    passes.add_global_dead_code_eliminate_pass()
    passes.add_strip_dead_prototype_pass()
    passes.run(module, builder)
    module.verify()
    return str(module)


def _machine(target: Target):
    import llvmlite.binding as llvm

    return llvm.Target.from_triple(target.triple).create_target_machine(
        cpu=target.cpu, features=target.features, opt=2, reloc="pic" if target.pointer_bits == 64 else "static",
        codemodel="small",
    )


def emit_object(ir: str, target: Target) -> bytes:
    """An ELF relocatable object of the (retargeted) IR for ``target``."""
    import llvmlite.binding as llvm

    _initialize()
    module = llvm.parse_assembly(ir)
    return _machine(target).emit_object(module)
