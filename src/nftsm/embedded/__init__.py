"""The scenario's controller as a C library for robots and microcontrollers (``nftsm export-controller``).

:mod:`nftsm.embedded.compile` builds C-ABI entries around the kernel's compiled controller,
:mod:`nftsm.embedded.targets` lowers them to an object file per target and
:mod:`nftsm.embedded.export` writes the header, the object and a README. See ``docs/embedded.md``.
"""
