"""Command line: ``vaultopt simulate | pole | optimise | compare | export | sweep | athlete``.

Parsing and printing only; the work is in the layers below. Errors in the user's input end with
one line on stderr naming the file, the key and the problem, exit status 2, and nothing written.
SIGINT and SIGTERM stop any command with one line, exit status 130 / 143, nothing written and an
earlier result left as it was (``vaultopt._interrupt``; the result directory is swapped in
atomically by ``vaultopt.results.store``).
"""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

from vaultopt._interrupt import Interrupted, handle_signals, requested
from vaultopt._runtime import native_stderr
from vaultopt._version import __version__
from vaultopt.cli.errors import UserError
from vaultopt.problem.validate import ProblemError
from vaultopt.results.store import ResultError, abandon_writes, written

#: command -> the module of ``vaultopt.cli`` that defines its arguments (``register``) and runs
#: it. Only the module of the command given is imported (``build_parser``): importing every
#: command's module loads matplotlib (~0.5 s of a 4 s ``optimise``, docs/benchmarks.md), which
#: only the commands that draw need. The one exception to "module-level imports only"
#: (docs/architecture.md) besides the package facade; tests/test_layers.py checks the table.
COMMANDS = {"simulate": "simulate", "pole": "simulate", "optimise": "optimise",
            "compare": "report", "export": "report", "pole-curves": "pole_curves",
            "sweep": "sweep", "athlete": "athlete"}

EXAMPLES = {
    "simulate": "example:\n  vaultopt simulate problems/reijne2016.toml --out results/reijne2016-handtuned",
    "pole": "example:\n  vaultopt pole --stiffness 2522 --length 4.57 --chord 4.113 --moment 200 --json",
    "optimise": "example:\n  vaultopt optimise problems/reijne2016.toml --out results/reijne2016",
    "compare": "example:\n  vaultopt compare results/reijne2016 results/reijne2016-handtuned --out results/compare",
    "export": "example:\n  vaultopt export results/reijne2016 --rate 100",
    "pole-curves": "example:\n  vaultopt pole-curves --stiffness 2522 --length 4.57 --out results/reijne2016-pole-curves",
}


def command_module(command: str):
    """The module of ``vaultopt.cli`` of a command of ``COMMANDS`` (imported now)."""
    return importlib.import_module(f"vaultopt.cli.{COMMANDS[command]}")


class _Parser(argparse.ArgumentParser):
    """argparse's parser whose errors are one line, as vaultopt's own ("vaultopt sweep: error:
    argument --technique: invalid choice: ...", and where to find the options), not the usage
    block first; exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} ({self.prog} -h lists the options)\n")


def build_parser(command: str | None = None,
                 version_only: bool = False) -> argparse.ArgumentParser:
    """The argument parser: of ``command`` only when it is one of ``COMMANDS`` (only its module
    imported), of none for ``vaultopt --version`` (``version_only``: 0.9 s -> 0.2 s, no
    matplotlib), else of every command (``vaultopt --help``, a mistyped command)."""
    p = _Parser(
        prog="vaultopt", description="Pole-vault technique optimisation: elastica pole, "
        "two-segment athlete, direct collocation (CasADi/Ipopt).",
        epilog="example:\n  vaultopt optimise problems/reijne2016.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"vaultopt {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    names = ([command] if command in COMMANDS else
             [] if command is None and version_only else list(COMMANDS))
    modules = {n: command_module(n) for n in names}

    def add(name, help_):
        epilog = EXAMPLES.get(name) or getattr(modules.get(name), "EXAMPLE", None)
        return sub.add_parser(name, help=help_, description=help_, epilog=epilog,
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    for module in dict.fromkeys(modules.values()):
        # each command in its module (one module may define two commands)
        module.register(add)
    return p


def _command(argv) -> str | None:
    """The command named in the arguments: the first that is not an option."""
    return next((x for x in argv if not x.startswith("-")), None)


#: seconds an interrupted command has to unwind before the process ends without unwinding
GRACE_S = 1.0


class _Stop:
    """How an interrupted command ends: one line, exit status 128 + signal, nothing written.

    Inside :func:`vaultopt._interrupt.handle_signals` the signal raises ``Interrupted`` in the
    running code, and the command unwinds (temporary directories removed, an earlier result in
    place). Code that calls into CasADi can lose that exception (SWIG clears Python errors
    while it tries overloads), so the first signal also starts a timer: if the command has not
    ended ``GRACE_S`` later, the timer waits for a result directory being swapped in, removes
    the temporary ones (``results.store.abandon_writes``), prints the line and ends the
    process.
    """

    def __init__(self):
        self.command = ""
        self.before = len(written())
        self.timer = None
        self.ending = threading.Lock()   # the main thread or the timer: one of them ends
        self.inner = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        for s in self.inner:
            signal.signal(s, self._handler)

    def _handler(self, signum, frame):
        if self.timer is None:
            self.timer = threading.Timer(GRACE_S, self._end_now, (signum,))
            self.timer.daemon = True
            self.timer.start()
        self.inner[signum](signum, frame)   # records the signal, raises Interrupted

    def message(self, signum) -> str:
        new = written()[self.before:]
        what = f"wrote {new[-1]}/ before it" if new else "nothing written"
        cmd = f"vaultopt {self.command}" if self.command else "vaultopt"
        return f"{cmd}: interrupted ({signal.Signals(signum).name}); {what}"

    def end(self, signum) -> int:
        """The main thread's end of an interrupted command: the exit status."""
        self.ending.acquire()          # if the timer is ending the process, wait for it
        for s in self.inner:           # a second Ctrl-C changes nothing now
            signal.signal(s, signal.SIG_IGN)
        if self.timer is not None:
            self.timer.cancel()
        print(self.message(signum), file=sys.stderr)
        return 128 + int(signum)

    def _end_now(self, signum):
        if not self.ending.acquire(blocking=False):
            return
        abandon_writes()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        # not os.write(2, ...): inside a simulation descriptor 2 is captured (native_stderr)
        native_stderr.write_to_terminal(self.message(signum) + "\n")
        os._exit(128 + int(signum))


def main(argv=None) -> int:
    """Run one command; returns the exit status (0 done, 1 done but failed: no vault / not
    converged, 2 bad input, 130 / 143 interrupted by SIGINT / SIGTERM: nothing written, an
    earlier result intact; 141 when the output pipe closed, e.g. ``| head``)."""
    with handle_signals():
        stop = _Stop()
        try:
            argv = sys.argv[1:] if argv is None else list(argv)
            command = _command(argv)
            # named already while its module is imported (a signal then names the command)
            stop.command = command if command in COMMANDS else ""
            parser = build_parser(command, version_only="--version" in argv
                                  and "--help" not in argv and "-h" not in argv)
            a = parser.parse_args(argv)
            if not getattr(a, "command", None):
                parser.print_help()
                return 2
            stop.command = a.command
            try:
                status = a.func(a)
                # a signal whose exception was lost inside CasADi: still an interrupted run
                return stop.end(requested()) if requested() else status
            except (UserError, ProblemError, ResultError) as exc:
                if requested():
                    return stop.end(requested())
                print(f"vaultopt {a.command}: error: {exc}", file=sys.stderr)
                return 2
        except Interrupted as exc:
            return stop.end(exc.signum)
        except BrokenPipeError:   # `vaultopt ... | head`: the reader has gone; the work is done
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())    # no second error when Python flushes
            return 141                               # 128 + SIGPIPE, as the shell reports it
        except Exception:
            if requested():   # an Interrupted turned into another error inside CasADi
                return stop.end(requested())
            raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
