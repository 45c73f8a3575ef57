"""A node whose work is delivered leaves within a bound, even if rclpy's teardown never returns.

rclpy's native teardown (the Fast DDS entities' destruction) can block for ever below
Python while it holds the GIL.  Then no Python code runs again in the process: not a
watchdog thread, not a signal handler, not os._exit.  So the bound is kept by the C library:
two POSIX timers whose expiry runs a C function in a thread of its own (SIGEV_THREAD), one
calling _exit() with the node's own exit code, the other, a little earlier, warnx() with
the warning line.  Neither needs the interpreter, and a process that ends in time never
hears of them.
"""

from __future__ import annotations

import ctypes
import faulthandler

SIGEV_THREAD = 2  # <bits/sigevent-consts.h>
CLOCK_MONOTONIC = 1  # <time.h>
SIGEVENT_SIZE = 64  # glibc's struct sigevent, whatever the word size
# The line's thread starts first and needs one write; the exit does not wait for it.
EXIT_AFTER_LINE = 0.5  # s


class _Sigevent(ctypes.Structure):
    _fields_ = [
        ("value", ctypes.c_void_p),  # union sigval: the argument the function is called with
        ("signo", ctypes.c_int),
        ("notify", ctypes.c_int),
        ("function", ctypes.c_void_p),
        ("attributes", ctypes.c_void_p),
        ("_pad", ctypes.c_byte * (SIGEVENT_SIZE - 2 * ctypes.sizeof(ctypes.c_int)
                                  - 3 * ctypes.sizeof(ctypes.c_void_p))),
    ]


class _Timespec(ctypes.Structure):
    _fields_ = [("sec", ctypes.c_long), ("nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("interval", _Timespec), ("value", _Timespec)]


def warning(name: str, code: int, seconds: float) -> str:
    return (f"[{name}] warning: rclpy's teardown did not return within {seconds:g} s after "
            f"the node's work was delivered; exiting with its code ({code}) without it")


def arm(name: str, code: int, seconds: float) -> None:
    """From now on the process ends within `seconds` (plus the line's head start): if it is
    still there, it prints `warning(...)` on stderr and exits with `code`.

    Only for a process that is about to end: nothing disarms it.  Without POSIX timers
    (not glibc), faulthandler keeps the bound instead, with its stack dump and exit code 1:
    a teardown that hangs is then a failure, as it would be without any bound.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        timers = _Timers(libc)
        leave, warn = _address(libc._exit), _address(libc.warnx)
        progname = ctypes.c_void_p.in_dll(libc, "program_invocation_short_name")
        libc.strdup.restype = ctypes.c_void_p
    except (OSError, AttributeError, ValueError):
        faulthandler.dump_traceback_later(seconds, exit=True)
        return
    if not timers.start(leave, code & 0xFF, seconds + EXIT_AFTER_LINE):
        faulthandler.dump_traceback_later(seconds, exit=True)
        return
    # warnx() prints "<program name>: <text>", so the line's head becomes the program's
    # name.  Both strings are C's own copies: the interpreter may be gone when they are read.
    head, _, text = warning(name, code, seconds).partition(": ")
    progname.value = libc.strdup(head.encode())
    message = libc.strdup(text.replace("%", "%%").encode())
    if progname.value and message:
        timers.start(warn, message, seconds)


def _address(function: ctypes._NamedFuncPointer) -> int:
    address = ctypes.cast(function, ctypes.c_void_p).value
    if address is None:
        raise ValueError("a C function without an address")
    return address


class _Timers:
    def __init__(self, libc: ctypes.CDLL) -> None:
        self.create, self.settime = libc.timer_create, libc.timer_settime
        self.create.argtypes = [ctypes.c_int, ctypes.POINTER(_Sigevent),
                                ctypes.POINTER(ctypes.c_void_p)]
        self.settime.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(_Itimerspec),
                                 ctypes.c_void_p]

    def start(self, function: int, argument: int, after: float) -> bool:
        """Once, `after` s from now, call the C function at `function` with `argument`, in
        a new thread."""
        event = _Sigevent(value=argument, notify=SIGEV_THREAD, function=function)
        timer = ctypes.c_void_p()
        if self.create(CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
            return False
        whole = int(after)
        when = _Itimerspec(value=_Timespec(whole, int((after - whole) * 1e9)))
        return bool(self.settime(timer, 0, ctypes.byref(when), None) == 0)
