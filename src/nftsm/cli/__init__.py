"""The ``nftsm`` command line: :mod:`~nftsm.cli.main` (the group and single-run commands) and
:mod:`~nftsm.cli.sweep` (sweeps and tuning)."""
