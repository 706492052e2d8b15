"""How the command-line tools and nodes end: on a user's mistake, one line and exit status 1;
on SIGINT or SIGTERM, a clean stop that keeps the work.

A user error is a bad parameter or flag, a missing, corrupt or unreadable file, an
unwritable folder: the line names the parameter or file and what is wrong. Set
``DAC_ROS_DEBUG=1`` to get the traceback as well.
"""
from __future__ import annotations

import os
import signal
import sys
import traceback

#: Exceptions that mean "the user's input is wrong" (ValueError covers BagError,
#: CheckpointError and ParameterError; OSError covers missing and unwritable paths).
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, KeyError)
DEBUG_ENV = "DAC_ROS_DEBUG"


def one_line(program: str, error: BaseException) -> str:
    if isinstance(error, KeyError) and error.args:
        text = str(error.args[0])
    elif isinstance(error, OSError) and error.filename is not None and error.strerror:
        text = f"{error.filename}: {error.strerror}"
    else:
        text = str(error)
    text = " ".join(text.split()) or type(error).__name__
    return f"{program}: error: {text}"


def report(program: str, error: BaseException) -> int:
    """Print ``error`` as one line on stderr (and its traceback if ``DAC_ROS_DEBUG`` is set); returns 1."""
    if os.environ.get(DEBUG_ENV):
        traceback.print_exception(error)
    print(one_line(program, error), file=sys.stderr, flush=True)
    return 1


class StopRequest:
    """A signal handler for SIGINT and SIGTERM that records the first signal and lets the program
    stop at its next safe point (between callbacks, between environment steps) instead of being
    cut mid-update; later signals while it stops are ignored, so a checkpoint is never cut in half."""

    def __init__(self) -> None:
        self.signal: str | None = None

    def __call__(self, signum: int, frame) -> None:  # noqa: ANN001 - signal handler signature
        if self.signal is None:
            self.signal = signal.Signals(signum).name

    def install(self) -> "StopRequest":
        signal.signal(signal.SIGINT, self)
        signal.signal(signal.SIGTERM, self)
        return self
