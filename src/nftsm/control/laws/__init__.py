"""The built-in speed-loop laws, one module each; every module registers its laws with
:func:`nftsm.control.registry.register_law` when imported (the registry imports them all)."""
