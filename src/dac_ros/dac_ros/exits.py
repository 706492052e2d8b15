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
    """A signal handler for SIGINT and SIGTERM that records the first signal; later signals while the
    program stops are ignored, so a checkpoint is never cut in half.

    With ``interrupt`` (an exception class) the first signal also raises it at once, wherever the
    program is (the in-process trainer: an evaluation can take minutes); without, the program
    polls :attr:`signal` at its safe points (the nodes: between callbacks)."""

    def __init__(self, interrupt: type[BaseException] | None = None) -> None:
        self.signal: str | None = None
        self.interrupt = interrupt
        self._previous: dict = {}

    def __call__(self, signum: int, frame) -> None:  # noqa: ANN001 - signal handler signature
        if self.signal is not None:
            return
        self.signal = signal.Signals(signum).name
        if self.interrupt is not None:
            raise self.interrupt(self.signal)

    def install(self) -> "StopRequest":
        self._previous = {sig: signal.signal(sig, self) for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def uninstall(self) -> None:
        """Put back the handlers :meth:`install` replaced (a caller that runs on, such as a test)."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}
