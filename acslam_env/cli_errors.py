"""Errors as command lines report them: one ``error: ...`` line on stderr and an exit status,
the same for every command line of the project (``python -m evaluate ...``, ``python -m train
...``, ``python -m train.marl``, ``python -m train.ray_rollouts``).

It lives in the installed package, beside ``acslam_env.cli_settings``, because both ``evaluate/``
and ``train/`` use it and neither may import the other; from a checkout and from an install
(console scripts) alike, ``acslam_env`` is what both can import.

Exit statuses:

- ``EXIT_OUTPUT`` (1): a file could not be written or read: an ``OSError`` that is not an
  ``ACSlamError`` (a missing map file is the user's setting), or one of the ``output``
  classes a command names (the sweep's ``OutputError``, an ``ACSlamError`` too).
- ``EXIT_USAGE`` (2): a bad setting or command line: any other ``ACSlamError``.
- ``EXIT_INTERRUPTED`` (130): Ctrl-C, when the command says what an interrupt leaves behind.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

from acslam_env.errors import ACSlamError

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_OUTPUT",
    "EXIT_USAGE",
    "program_name",
    "run_command",
]

EXIT_OUTPUT, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


def run_command(
    command: Callable[[], int | None],
    *,
    output: tuple[type[BaseException], ...] = (),
    output_context: str = "",
    interrupted: str | None = None,
) -> int:
    """Run ``command()`` and return its exit status (None counts as 0); an error it raises
    becomes one ``error: ...`` line on stderr and the status the module docstring gives.

    Args:
        command: the command's work, returning its status or None.
        output: ``ACSlamError`` classes that mean the output failed (status 1, not 2).
        output_context: what failed, written before an ``OSError``'s own message
            (``error: CONTEXT: MESSAGE``), e.g. ``cannot write the video 'x.gif'``.
        interrupted: the line to print after Ctrl-C (status 130); None lets the interrupt
            through.
    """
    try:
        return command() or 0
    except ACSlamError as err:
        _print_error(err)
        return EXIT_OUTPUT if isinstance(err, output) else EXIT_USAGE
    except OSError as err:
        _print_error(f"{output_context}: {err}" if output_context else err)
        return EXIT_OUTPUT
    except KeyboardInterrupt:
        if interrupted is None:
            raise
        print(f"\n{interrupted}", file=sys.stderr)
        return EXIT_INTERRUPTED


def program_name(module: str) -> str:
    """How the user called the command, for its usage line: the console script
    (``acslam-evaluate``, ``acslam-train``) or ``python -m MODULE`` from a checkout."""
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    return script if script.startswith("acslam-") else f"python -m {module}"


def _print_error(message: object) -> None:
    print(f"error: {message}", file=sys.stderr)
