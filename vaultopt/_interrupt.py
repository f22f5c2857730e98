"""Stopping on SIGINT (Ctrl-C) and SIGTERM at any moment, even inside Ipopt or IDAS.

CasADi catches Python exceptions raised inside its callbacks (Ipopt then reports
``NonIpopt_Exception_Thrown`` and goes on), so a signal must not rely on an exception alone.
:func:`handle_signals` installs handlers that record the signal *and* raise
:class:`Interrupted` (which stops plain Python code at once); code that calls into CasADi asks
:func:`requested` inside its callbacks (the Ipopt iteration callback returns "stop") and calls
:func:`check` after every CasADi call, which raises :class:`Interrupted` if a signal came in.
"""
from __future__ import annotations

import contextlib
import signal
import sys
import threading

_requested: list[int] = []


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal; ``signum`` is SIGINT or SIGTERM, ``exit_status`` 130 / 143."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_status(self) -> int:
        return 128 + int(self.signum)


def requested() -> int | None:
    """The signal received since the handlers were installed, or None."""
    return _requested[0] if _requested else None


def check() -> None:
    """Raise :class:`Interrupted` if a signal was received (call after every CasADi call)."""
    if _requested:
        raise Interrupted(_requested[0])


def _handler(signum, frame):
    if not _requested:
        _requested.append(signum)
    raise Interrupted(signum)


@contextlib.contextmanager
def handle_signals():
    """SIGINT and SIGTERM recorded and raised as :class:`Interrupted` while inside."""
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    _requested.clear()
    try:
        for s in old:
            signal.signal(s, _handler)
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _requested.clear()


@contextlib.contextmanager
def interruptible_imports():
    """For the package's imports (``vaultopt/__init__.py``): a SIGINT during the block ends it
    with KeyboardInterrupt, as Python's default handler does, also when the exception was lost
    inside a C extension (CasADi's SWIG layer clears Python errors while it tries overloads, and
    the package builds CasADi functions at import). Only where Python's default handler is in
    place, in the main thread; the handler is restored at the end."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    got = []

    def record(signum, frame):
        got.append(signum)
        signal.default_int_handler(signum, frame)

    signal.signal(signal.SIGINT, record)
    try:
        yield
    except KeyboardInterrupt:
        _one_line_at_start()
        raise
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if got:
        _one_line_at_start()
        raise KeyboardInterrupt


#: what the vaultopt command prints when a signal ends it before a command runs
AT_START = "vaultopt: interrupted (SIGINT) while starting; nothing written"


def _one_line_at_start():
    """In the ``vaultopt`` command (not a user's own script or session), a SIGINT during the
    package's imports ends with one line, as one later does, instead of Python's traceback of
    whatever was being imported: ``sys.excepthook`` prints :data:`AT_START` for the
    KeyboardInterrupt (Python still ends the process by SIGINT: shell status 130)."""
    from pathlib import Path   # (here: the module is imported before the package's imports)
    argv0 = Path(sys.argv[0]) if sys.argv and sys.argv[0] else None
    # ``python -m vaultopt``: while runpy imports the package, sys.argv[0] is still "-m"
    orig = list(getattr(sys, "orig_argv", ()))
    by_m = any(a == "-m" and b == "vaultopt" for a, b in zip(orig, orig[1:]))
    if argv0 is None or not (argv0.name == "vaultopt" or (argv0.name == "__main__.py"
                                                          and argv0.parent.name == "vaultopt")
                             or (str(argv0) == "-m" and by_m)):
        return
    previous = sys.excepthook

    def hook(tp, value, tb):
        if issubclass(tp, KeyboardInterrupt):
            sys.stderr.write(AT_START + "\n")
        else:
            previous(tp, value, tb)
    sys.excepthook = hook
