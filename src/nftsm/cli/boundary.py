"""The command line's error boundary: a mistake the user can fix ends the command with one
message and exit status 2, never a traceback.

Every command of ``nftsm`` runs inside :class:`BoundaryGroup.invoke`, which turns

* an :class:`~nftsm.errors.NftsmError` (bad scenario, sweep, result folder, budget, ...) into
  ``Error: <message>`` with exit status 2 (a run that diverged: exit status 1, as before);
* an :class:`OSError` (missing file, permission denied, read-only or full file system, ...) into
  one line naming the file, what failed and what to do, exit status 2;
* a :class:`UnicodeDecodeError` (a binary file where text was expected) into exit status 2;
* a :class:`MemoryError` into exit status 2 with the way out;

and shows a warning (a damaged sweep part skipped, a stale lock removed) as ``Warning: ...``.

Anything else is a programming error and still shows its traceback.
"""

from __future__ import annotations

import click


class UserError(click.ClickException):
    """A user mistake, shown as ``Error: ...`` with exit status 2."""

    exit_code = 2


def user_error(error: BaseException) -> click.ClickException | None:
    """The :class:`click.ClickException` a user-causable ``error`` stands for, or None for a programming error."""
    from nftsm.errors import NftsmError, SimulationDiverged
    from nftsm.files import describe_os_error

    if isinstance(error, SimulationDiverged):
        return click.ClickException(str(error))  # exit status 1: the run stopped, the input was valid
    if isinstance(error, NftsmError):
        return UserError(str(error))
    if isinstance(error, OSError):
        return UserError(describe_os_error(error))
    if isinstance(error, UnicodeDecodeError):
        return UserError(f"a file is not UTF-8 text ({error.reason} at byte {error.start}; a binary file?); give a text file")
    if isinstance(error, MemoryError):
        return UserError("out of memory; try a shorter simulation.duration, a larger simulation.dt or fewer runs")
    return None


class BoundaryGroup(click.Group):
    """A click group whose every command runs inside the error boundary (see the module docstring)."""

    def invoke(self, ctx: click.Context):
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("default", category=UserWarning)  # nftsm's warnings, once each
            # numba's note on code that takes functions as values: the kernel's design (nftsm.jit.intrinsics)
            warnings.filterwarnings("ignore", message=".*First-class function type feature is experimental")
            warnings.showwarning = _show_warning  # "Warning: ...", without Python's source line
            return self._invoke(ctx)

    def _invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort, SystemExit, KeyboardInterrupt):
            raise
        except Exception as error:
            converted = user_error(error)
            if converted is None:
                raise
            raise converted from None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning shown to a user of the command line: ``Warning: <message>`` on standard error."""
    click.echo(f"Warning: {message}", err=True)


def run_user_code(function, *args, **kwargs):
    """Call ``function``; an :class:`~nftsm.errors.NftsmError` it raises becomes a :class:`UserError`."""
    from nftsm.errors import NftsmError

    try:
        return function(*args, **kwargs)
    except NftsmError as error:
        raise UserError(str(error)) from None


class RegistryChoice(click.Choice):
    """A :class:`click.Choice` of the names of a registry (:mod:`nftsm.records`), read when the
    choices are first needed (parsing, ``--help``), so that defining a command imports nothing.

    Parameters
    ----------
    registry : str
        ``"module:attribute"`` of the registry.
    """

    def __init__(self, registry: str):
        super().__init__((), case_sensitive=True)
        self._registry = registry

    @property
    def choices(self):
        import importlib

        module, _, attribute = self._registry.partition(":")
        return getattr(importlib.import_module(module), attribute).names()

    @choices.setter
    def choices(self, value):  # click's __init__ sets it
        pass
