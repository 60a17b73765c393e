"""The package's errors: one root, :class:`NftsmError`, and one class per kind of failure.

Every error a user can cause (a bad scenario, sweep or tuning option, a run that diverged) is an
:class:`NftsmError`, so a caller that drives nftsm can catch them all in one place; each also
derives from the built-in exception it has always been (``ValueError`` for bad input,
``RuntimeError`` for a run that stopped), so existing handlers keep working.
"""

from __future__ import annotations

import numpy as np


class NftsmError(Exception):
    """Root of every error nftsm raises on purpose."""


class ScenarioError(NftsmError, ValueError):
    """A scenario field is missing, unknown or out of range; the message names each one."""


class SweepError(NftsmError, ValueError):
    """A sweep file, a sweep output folder or a sweep option is invalid; the message says why."""


class SweepInterrupted(SweepError):
    """The sweep stopped early (Ctrl-C); finished chunks are kept for ``resume``."""


class TuneError(NftsmError, ValueError):
    """A tuning option is invalid (parameter, range, objective or constraint); the message says why."""


class LeagueError(NftsmError, ValueError):
    """A league spec, a league output folder or a league option is invalid; the message names the field, the value and what is allowed."""


class MujocoPlantError(NftsmError, ValueError):
    """A MuJoCo plant option is out of range; the message names the option and its value."""


class RegistrationError(NftsmError, ValueError):
    """A record of a registry (a law, a reference or disturbance kind, an output format) is malformed or its name is taken."""


LawRegistrationError = RegistrationError
"""What :func:`nftsm.register_law` raises: :class:`RegistrationError` by the name the laws know it by."""


class SimulationDiverged(NftsmError, RuntimeError):
    """The state became NaN/Inf or left the bound; ``time`` and ``state`` say where.

    Parameters
    ----------
    reason : str
        What went wrong.
    time_s : float
        Time (s) of the bad state.
    state : numpy.ndarray
        The state at that time.
    names : list of str
        Names of the state's components, for the message.
    """

    def __init__(self, reason: str, time_s: float, state: np.ndarray, names: list[str]):
        self.time = time_s
        self.state = np.array(state)
        shown = ", ".join(f"{n}={v:.6g}" for n, v in zip(names, self.state))
        super().__init__(f"simulation stopped at t={time_s:.6g} s: {reason}; state: {shown}")


class SingularControl(SimulationDiverged):
    """A terminal sliding-mode law met its singularity (unbounded demand as int e -> 0, e != 0)."""


class ResultFolderError(NftsmError, ValueError):
    """A result folder is missing, incomplete, damaged, not a run, or taken; the message names the file and the way out."""


class FolderLocked(ResultFolderError):
    """Another live process is writing the folder; the message names it and the lock file."""


class BudgetError(NftsmError, ValueError):
    """A run or sweep would exceed the memory or disk budget; the message gives the estimate and the way out."""
