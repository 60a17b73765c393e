"""The command line's error boundary: a mistake the user can fix ends the command with one
message and exit status 2, never a traceback."""

from __future__ import annotations

import click


class UserError(click.ClickException):
    """A user mistake, shown as ``Error: ...`` with exit status 2."""

    exit_code = 2


def run_user_code(function, *args, **kwargs):
    """Call ``function``; an :class:`~nftsm.errors.NftsmError` it raises becomes a :class:`UserError`."""
    from nftsm.errors import NftsmError

    try:
        return function(*args, **kwargs)
    except NftsmError as error:
        raise UserError(str(error)) from None
