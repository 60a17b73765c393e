"""LLVM-level intrinsics of the compiled code, each with a pure-Python twin.

Each is a numba intrinsic that emits the LLVM the compiled code needs, or, when numba's
compilation is off (``NUMBA_DISABLE_JIT=1``, read when this module is imported), a plain Python
function that does the same on numpy arrays, so a lane loop can be stepped through in a debugger:

* :func:`stack_vector` - a small float64 array on the caller's stack (no allocation);
* :func:`lane_column` - a constant-stride view of one lane of a structure-of-arrays block;
* :func:`function_at` - the compiled function whose C callback is at an address (a first-class
  function from an integer, which costs nothing to pass from Python);

and :class:`NoAliasCompiler`, numba's pipeline with LLVM ``noalias`` on array arguments.
"""

from __future__ import annotations

import warnings

import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils, config
from numba.core.compiler import Compiler
from numba.core.types import FunctionType
from numba.extending import intrinsic

LANES = 64
"""Robots per lockstep chunk (the stride of :func:`lane_column`)."""


class NoAliasCompiler(Compiler):
    """numba's pipeline with ``Flags.noalias``: LLVM ``noalias`` on every array argument's data.

    A promise, not a check: the arrays passed to a function compiled with it never overlap.
    """

    def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
        flags.noalias = True
        super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)


EXPERIMENTAL_FUNCTIONS = "First-class function type feature is experimental"
"""numba's warning on every compile of code that takes a function as a value (the kernel takes the run's
kinds so, by design); silenced here for every user of nftsm."""
warnings.filterwarnings("ignore", message=".*" + EXPERIMENTAL_FUNCTIONS)  # numba may colour the message


def _python_stack_vector(size):
    """A float64 array of ``size`` values (a literal int) on the stack of the calling function.

    Compiled: no allocation and no reference count; once the function that indexes it is inlined
    with constant indices, LLVM keeps its values in registers. Its contents start undefined, and it
    lives only as long as the calling function's frame. In Python: ``numpy.empty(size)``.
    """
    return np.empty(size)


def _stack_array_codegen(count: int, dtype):
    """The codegen of a 1-d C array of ``count`` values of ``dtype`` on the caller's stack."""
    array_type = types.Array(dtype, 1, "C")

    def codegen(context, builder, signature, args):
        value_type = context.get_value_type(dtype)
        data = cgutils.alloca_once(builder, value_type, size=max(count, 1))
        array = context.make_array(array_type)(context, builder)
        intp = context.get_value_type(types.intp)
        itemsize = context.get_abi_sizeof(value_type)
        context.populate_array(
            array, data=data, shape=[ir.Constant(intp, count)], strides=[ir.Constant(intp, itemsize)],
            itemsize=ir.Constant(intp, itemsize), meminfo=None,
        )
        return array._getvalue()

    return array_type, codegen


@intrinsic
def _stack_vector(typingctx, size):
    if not isinstance(size, types.IntegerLiteral):
        return None
    array_type, codegen = _stack_array_codegen(size.literal_value, types.float64)
    return array_type(size), codegen


@intrinsic
def _stack_vector_like(typingctx, size, like):
    if not isinstance(size, types.IntegerLiteral) or not isinstance(like, types.Float):
        return None
    array_type, codegen = _stack_array_codegen(size.literal_value, like)
    return array_type(size, like), codegen


def _python_stack_vector_like(size, like):
    """:func:`stack_vector` of the floating-point type of ``like`` (float64, or float32 in a
    single-precision recompile): ``numpy.empty(size, type(like))`` in Python."""
    return np.empty(size, dtype=np.float32 if isinstance(like, np.float32) else np.float64)


stack_vector = _python_stack_vector if config.DISABLE_JIT else _stack_vector
stack_vector_like = _python_stack_vector_like if config.DISABLE_JIT else _stack_vector_like


def _python_lane_column(block, lane, rows):
    """Lane ``lane`` of the flat ``(rows, LANES)`` block ``block`` as a view of ``rows`` values:
    element ``k`` is ``block[k * LANES + lane]`` (``lane`` may include a row offset,
    ``row * LANES + lane``).

    Compiled, the view's stride is the constant ``LANES`` values (a slice ``block[lane::LANES]``
    takes its stride from the run-time strides of ``block``, which keeps a lane loop over it
    scalar); ``rows`` must be a literal int. In Python: that slice.
    """
    return block[lane:lane + rows * LANES:LANES]


@intrinsic
def _lane_column(typingctx, block, lane, rows):
    if not isinstance(rows, types.IntegerLiteral) or block != types.Array(types.float64, 1, "C"):
        return None
    count = rows.literal_value
    view_type = types.Array(types.float64, 1, "A")

    def codegen(context, builder, signature, args):
        parent = context.make_array(signature.args[0])(context, builder, args[0])
        data = builder.gep(parent.data, [args[1]])
        view = context.make_array(view_type)(context, builder)
        intp = context.get_value_type(types.intp)
        context.populate_array(
            view, data=data, shape=[ir.Constant(intp, count)], strides=[ir.Constant(intp, 8 * LANES)],
            itemsize=ir.Constant(intp, 8), meminfo=None,
        )
        return view._getvalue()

    return view_type(block, types.intp, rows), codegen


lane_column = _python_lane_column if config.DISABLE_JIT else _lane_column


_PYTHON_FUNCTIONS: dict[int, object] = {}


def remember_callback(address: int, function) -> None:
    """Note that the C callback at ``address`` runs ``function`` (its Python twin, for :func:`function_at`
    under ``NUMBA_DISABLE_JIT``)."""
    _PYTHON_FUNCTIONS[int(address)] = function


_CALLBACKS: dict[tuple, tuple] = {}


def c_callbacks(key: tuple, signatures, functions) -> tuple:
    """``functions`` compiled as C callbacks of ``signatures`` (numba ``cfunc`` objects, cached on
    disk when a function's module has a file), made once per ``key`` and kept alive here; each
    address noted with :func:`remember_callback`. Compiled code called from Python takes them as
    their addresses (:func:`function_at`), so it is compiled once for every kind of a registry
    (observers, sensors)."""
    from numba import cfunc

    if key not in _CALLBACKS:
        made = []
        for signature, function in zip(signatures, functions, strict=True):
            try:
                pointer = cfunc(signature, cache=True, error_model="numpy", _nrt=False)(function)
            except RuntimeError:  # no file to cache beside (a kind typed into a REPL or a notebook)
                pointer = cfunc(signature, error_model="numpy", _nrt=False)(function)
            remember_callback(pointer.address, function)
            made.append(pointer)
        _CALLBACKS[key] = tuple(made)
    return _CALLBACKS[key]


def function_at(signature):
    """A function ``at(address)`` giving the compiled function of ``signature`` whose C callback
    is at ``address`` (an int64), as a first-class function.

    Compiled code called from Python takes a function as this address: numba converts an integer
    argument at no cost, while a ``cfunc`` object argument costs microseconds of typing and
    unboxing at every call. The caller keeps the ``cfunc`` alive while its address is in use. In
    Python, ``at(address)`` is the function :func:`remember_callback` noted for the address.
    """
    function_type = FunctionType(signature)

    def at(address):
        try:
            return _PYTHON_FUNCTIONS[int(address)]
        except KeyError:
            raise LookupError(f"no Python function is known for the callback at {address:#x}") from None

    @intrinsic
    def _at(typingctx, address):
        if not isinstance(address, types.Integer):
            return None

        def codegen(context, builder, sig, args):
            function = cgutils.create_struct_proxy(function_type)(context, builder)
            void_pointer = context.get_value_type(types.voidptr)
            function.c_addr = builder.inttoptr(args[0], void_pointer)
            function.py_addr = ir.Constant(void_pointer, None)
            function.jit_addr = ir.Constant(void_pointer, None)  # null: called through c_addr, the C ABI
            return function._getvalue()

        return function_type(address), codegen

    return at if config.DISABLE_JIT else _at

