"""A time limit on closing the middleware, so that a node stopped with Ctrl-C or SIGTERM exits.

Destroying a node's publishers can hang inside Fast DDS, rarely: in 67 runs of the test that
stops the eight long-running executables together, the simulator's main thread once never came
back from rclpy's ``destroy_publisher``. Fast DDS has known deadlocks of this kind between a
thread tearing an endpoint down and its own event thread (eProsima/Fast-DDS#6502, open, is
one). rclpy makes those calls holding Python's GIL, so once one hangs no Python code runs again:
no thread, no signal handler, no ``os._exit``. The limit is therefore kept outside Python:

- a POSIX timer whose expiry runs ``_exit(status)`` on a thread the C library starts, so the
  process ends with the status it would have had (its own work, a checkpoint say, was done
  before the middleware was closed);
- just before it, :mod:`faulthandler` prints where every thread was, on stderr, so a hang says
  where it was.

Linux (glibc) only; elsewhere the limit falls back to faulthandler alone, which exits 1.
"""
from __future__ import annotations

import ctypes
import faulthandler
import sys
from contextlib import contextmanager
from typing import Iterator

#: How long closing the middleware may take before the process exits without it. A node closes
#: in well under a second; the limit only has to be longer than the slowest clean close.
TEARDOWN_LIMIT_S = 10.0
#: How long before the exit the threads' stacks are printed.
STACKS_LEAD_S = 0.5

_SIGEV_THREAD = 2
_CLOCK_MONOTONIC = 1


class _SigVal(ctypes.Union):
    _fields_ = [("sival_int", ctypes.c_int), ("sival_ptr", ctypes.c_void_p)]


class _SigEvent(ctypes.Structure):
    """glibc's ``struct sigevent`` (64 bytes on 64-bit Linux) for ``SIGEV_THREAD``."""

    _fields_ = [("sigev_value", _SigVal), ("sigev_signo", ctypes.c_int), ("sigev_notify", ctypes.c_int),
                ("sigev_notify_function", ctypes.c_void_p), ("sigev_notify_attributes", ctypes.c_void_p),
                ("_pad", ctypes.c_byte * 32)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _ITimerSpec(ctypes.Structure):
    _fields_ = [("it_interval", _TimeSpec), ("it_value", _TimeSpec)]


class ExitTimer:
    """``_exit(status)`` after ``seconds`` unless cancelled first, from a thread the C library
    starts (it needs no GIL). ``armed`` is False where the C library has no such timers."""

    def __init__(self, seconds: float, status: int) -> None:
        self._timer = ctypes.c_void_p()
        self.armed = False
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            create, settime, self._delete = libc.timer_create, libc.timer_settime, libc.timer_delete
            exit_now = ctypes.cast(libc._exit, ctypes.c_void_p).value
        except (AttributeError, OSError):
            return
        event = _SigEvent()
        event.sigev_notify = _SIGEV_THREAD
        event.sigev_value.sival_ptr = int(status) & 0xFF  # the int _exit reads from its one argument
        event.sigev_notify_function = exit_now
        if create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(self._timer)) != 0:
            return
        whole = int(seconds)
        when = _ITimerSpec(it_value=_TimeSpec(whole, int((seconds - whole) * 1e9)))
        if settime(self._timer, 0, ctypes.byref(when), None) != 0:
            self._delete(self._timer)
            return
        self.armed = True

    def cancel(self) -> None:
        if self.armed:
            self._delete(self._timer)
            self.armed = False


@contextmanager
def time_limit(status: int, seconds: float = TEARDOWN_LIMIT_S) -> Iterator[None]:
    """Run the block (closing the middleware) within ``seconds``: past them, print every thread's
    stack on stderr and exit the process with ``status``."""
    for stream in (sys.stdout, sys.stderr):  # what was printed so far must survive an _exit
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    timer = ExitTimer(seconds, status)
    try:
        faulthandler.dump_traceback_later(max(seconds - STACKS_LEAD_S, 0.01) if timer.armed else seconds,
                                          exit=not timer.armed, file=sys.__stderr__)
        stacks = True
    except (AttributeError, OSError, ValueError, RuntimeError):  # no usable stderr (a daemon)
        stacks = False
    try:
        yield
    finally:
        timer.cancel()
        if stacks:
            faulthandler.cancel_dump_traceback_later()


def close_ros(node, context=None, status: int = 0, seconds: float = TEARDOWN_LIMIT_S) -> None:
    """Destroy ``node`` (if any) and shut ``context`` down (rclpy's default one if None), within
    ``seconds``; past them the process exits with ``status`` (default 0), or 1 while an exception
    other than SystemExit is on its way out (called from a ``finally``)."""
    import rclpy

    error = sys.exc_info()[1]
    if error is not None and not isinstance(error, SystemExit):
        status = 1
    with time_limit(status, seconds):
        if node is not None:
            node.destroy_node()
        if context is None:
            rclpy.try_shutdown()
        else:
            context.try_shutdown()
