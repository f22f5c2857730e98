"""SIGINT and SIGTERM at any moment of a command: it ends within about a second with exit status
130 / 143 and one line, writes nothing, and an earlier result stays byte-identical (issue 9).

The commands run as subprocesses. A launcher says "ready" once Python has imported vaultopt
(the imports of CasADi, SciPy and Matplotlib take 0.5-1.5 s before vaultopt runs anything), so
the signals land at known moments of the command itself; one case signals during the imports.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import vaultopt.cli as cli
from vaultopt._interrupt import AT_START, Interrupted, handle_signals
from vaultopt.cli import main
from vaultopt.cli import simulate as cli_simulate
from vaultopt.results import store

ROOT = Path(__file__).resolve().parents[1]
REF = ROOT / "problems" / "reijne2016.toml"
LAUNCH = ("import sys, vaultopt.cli as c; sys.stderr.write('ready\\n'); sys.stderr.flush(); "
          "sys.exit(c.main(sys.argv[1:]))")
#: vaultopt run as `python -m vaultopt`, with SIGINT to itself 50 ms into its imports
EARLY = ("import os, runpy, signal, sys, threading; "
         "threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start(); "
         "sys.argv[0] = 'vaultopt'; runpy.run_module('vaultopt', run_name='__main__')")
EXIT_WITHIN_S = 2.0


def snapshot(path: Path) -> dict:
    return {p.relative_to(path).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(path.rglob("*"))}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """A slow problem (RK4, 0.2 ms steps: ~6 s of simulation), an earlier simulate result and
    an earlier export."""
    d = tmp_path_factory.mktemp("signals")
    text = REF.read_text()
    (d / "slow.toml").write_text(text + '\n[simulation]\nmethod = "rk4"\nrk4_step = 0.0002\n')
    assert main(["simulate", str(REF), "--out", str(d / "sim")]) == 0
    assert main(["export", str(d / "sim"), "--out", str(d / "export"), "--no-animation",
                 "--quiet"]) == 0
    return d


def interrupt(args, sig, delay, cwd, ready=True):
    """Run vaultopt with args, send sig `delay` s after it is ready (imports done), or (ready
    False) let it send itself SIGINT 50 ms into its imports; returns (exit status, seconds from the signal to the exit,
    stderr)."""
    cmd = [sys.executable, "-c", LAUNCH if ready else EARLY, *args]
    p = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    try:
        if ready:
            assert p.stderr.readline() == "ready\n"
        else:
            # the child signals itself 50 ms into vaultopt's imports (its own clock: a signal
            # sent by this process lands wherever the scheduler lets the child be, under load
            # even after the imports, or between fork and exec, where pytest's copy takes it)
            p.wait(timeout=60)
            return p.returncode, 0.0, p.stderr.read()
        time.sleep(delay)
        assert p.poll() is None, "the command ended before the signal"
        t0 = time.monotonic()
        p.send_signal(sig)
        p.wait(timeout=30)
        elapsed = time.monotonic() - t0
        return p.returncode, elapsed, p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()


def check(work, out, before, rc, elapsed, err, sig, cmd):
    assert rc == 128 + sig, (rc, err)
    assert elapsed < EXIT_WITHIN_S, elapsed
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines[-1] == f"vaultopt {cmd}: interrupted ({signal.Signals(sig).name}); nothing written", err
    assert "Traceback" not in err, err
    assert snapshot(out) == before                      # the earlier result, byte for byte
    hidden = [p.name for p in work.iterdir() if p.name.startswith(".")]
    assert hidden == [], hidden                         # no temporary directory beside it


@pytest.mark.parametrize("sig, delay", [(signal.SIGINT, 0.05), (signal.SIGTERM, 0.5),
                                        (signal.SIGINT, 1.5), (signal.SIGTERM, 1.5)])
def test_simulate_interrupted(work, sig, delay):
    out = work / "sim"
    before = snapshot(out)
    rc, elapsed, err = interrupt(["simulate", "slow.toml", "--out", "sim", "--force"], sig,
                                 delay, work)
    check(work, out, before, rc, elapsed, err, sig, "simulate")


@pytest.mark.parametrize("sig, delay", [(signal.SIGINT, 0.5), (signal.SIGTERM, 1.5)])
def test_export_interrupted(work, sig, delay):
    out = work / "export"
    before = snapshot(out)
    rc, elapsed, err = interrupt(["export", "sim", "--out", "export", "--force"], sig, delay,
                                 work)
    check(work, out, before, rc, elapsed, err, sig, "export")


def test_signal_while_python_imports(work):
    """Before vaultopt runs (imports) Python's own handling ends the process: by the signal
    (shell status 130), or, when the KeyboardInterrupt lands inside a C extension's import,
    by that library's ImportError (status 1, numpy's own traceback: not vaultopt's code);
    never a run that goes on, nothing written."""
    out = work / "sim"
    before = snapshot(out)
    rc, elapsed, err = interrupt(["simulate", "slow.toml", "--out", "sim", "--force"],
                                 signal.SIGINT, 0.0, work, ready=False)
    assert rc in (130, -signal.SIGINT) or (rc == 1 and "ImportError" in err), (rc, err)
    if rc != 1:
        # one line, not the traceback of whatever was being imported (vaultopt's own line, or
        # the command's if the signal came after the imports)
        assert "Traceback" not in err, err
        assert err.strip().splitlines()[-1] in (AT_START, "vaultopt simulate: interrupted "
                                                "(SIGINT); nothing written"), err
    assert elapsed < EXIT_WITHIN_S
    assert snapshot(out) == before
    assert [p.name for p in work.iterdir() if p.name.startswith(".")] == []


def test_signal_during_the_swap_undoes_it(tmp_path, monkeypatch):
    """A signal that arrives while the new directory is renamed into place (held back there)
    puts the old one back before it is delivered: the earlier result intact, nothing left."""
    out = tmp_path / "r"
    store.write_result_dir(out, {"a.txt": "old"}, kind="simulate")
    before, n_written = snapshot(out), len(store.written())
    real_rename = os.rename
    calls = []

    def rename(a, b):
        real_rename(a, b)
        calls.append((a, b))
        if len(calls) == 2:                 # the new directory has just been put in place
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(store.os, "rename", rename)
    with handle_signals():
        with pytest.raises(Interrupted) as ei:
            store.write_result_dir(out, {"a.txt": "new"}, force=True, kind="simulate")
    assert ei.value.exit_status == 143
    assert snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
    assert len(store.written()) == n_written          # "nothing written"


def test_a_lost_interrupt_still_stops(tmp_path, monkeypatch, capsys):
    """CasADi can swallow the Interrupted exception; the signal is recorded all the same, and
    the command ends as interrupted (here at the write: nothing written)."""
    monkeypatch.setattr(cli, "GRACE_S", 60.0)   # in-process: never end pytest itself
    real = cli_simulate.simulate_problem

    def swallowing(*a, **k):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        except Interrupted:
            pass                                 # what a SWIG overload attempt does
        return real(*a, **k)

    monkeypatch.setattr(cli_simulate, "simulate_problem", swallowing)
    out = tmp_path / "sim"
    assert main(["simulate", str(REF), "--out", str(out)]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "vaultopt simulate: interrupted (SIGINT); nothing written")
    assert list(tmp_path.iterdir()) == []


#: a launcher whose `simulate` hangs inside a stderr capture and swallows every Interrupted, as
#: a simulation inside IDAS can: only the grace timer can end it
HANG_CAPTURED = (
    "import sys, time, vaultopt.cli as c, vaultopt.cli.simulate as s\n"
    "from vaultopt._runtime import native_stderr\n"
    "def hang(*a, **k):\n"
    "    with native_stderr():\n"
    "        t = time.monotonic()\n"
    "        while time.monotonic() - t < 20:\n"
    "            try:\n"
    "                time.sleep(0.01)\n"
    "            except BaseException:\n"
    "                pass\n"
    "s.simulate_problem = hang\n"
    "sys.stderr.write('ready\\n'); sys.stderr.flush()\n"
    "sys.exit(c.main(sys.argv[1:]))\n")


def test_the_timer_ends_a_run_inside_a_captured_simulation_with_its_line(work):
    """The grace timer ends a command whose interrupt was lost inside a simulation, whose file
    descriptor 2 is captured (native_stderr): the one line still reaches the terminal. It was
    written into the capture and lost (a flaky test_export_interrupted[SIGTERM]: exit 143,
    no line)."""
    cmd = [sys.executable, "-c", HANG_CAPTURED, "simulate", str(REF), "--out", "hung"]
    p = subprocess.Popen(cmd, cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert p.stderr.readline() == "ready\n"
        time.sleep(1.0)   # problem read, inside the capture
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=30)
        elapsed = time.monotonic() - t0
        err = p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()
    assert p.returncode == 143, (p.returncode, err)
    assert cli.GRACE_S <= elapsed < EXIT_WITHIN_S, elapsed      # the timer ended it
    assert (err.strip().splitlines() or [""])[-1] == (
        "vaultopt simulate: interrupted (SIGTERM); nothing written"), err
    assert not (work / "hung").exists()


def test_a_signal_lost_during_the_package_imports_still_ends_them():
    """vaultopt/__init__.py imports inside _interrupt.interruptible_imports: a SIGINT whose
    KeyboardInterrupt a C extension swallowed (as CasADi's SWIG layer can) still ends the
    imports with KeyboardInterrupt; Python's handler is back afterwards."""
    from vaultopt._interrupt import interruptible_imports
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with interruptible_imports():
                try:
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(1.0)
                except KeyboardInterrupt:
                    pass                          # lost
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with interruptible_imports():             # no signal: nothing raised
            pass
    finally:
        signal.signal(signal.SIGINT, old)


@pytest.mark.parametrize("argv, orig, ours", [
    (["-m"], ["python", "-m", "vaultopt", "simulate"], True),     # python -m vaultopt
    (["/venv/bin/vaultopt"], ["/venv/bin/vaultopt", "simulate"], True),
    (["-m"], ["python", "-m", "mytool"], False),                  # another module's package
    (["myscript.py"], ["python", "myscript.py"], False),          # a user's own script
])
def test_one_line_at_start_only_for_the_vaultopt_command(monkeypatch, capsys, argv, orig, ours):
    """The one line of a SIGINT during the package's imports is printed for the ``vaultopt``
    command, also as ``python -m vaultopt`` (while runpy imports the package sys.argv[0] is
    still "-m": before, that case printed the traceback of whatever was being imported), and
    never for a user's own program that imports vaultopt."""
    from vaultopt import _interrupt
    monkeypatch.setattr(sys, "argv", argv)
    monkeypatch.setattr(sys, "orig_argv", orig, raising=False)
    monkeypatch.setattr(sys, "excepthook", sys.__excepthook__)
    _interrupt._one_line_at_start()
    sys.excepthook(KeyboardInterrupt, KeyboardInterrupt(), None)
    err = capsys.readouterr().err
    assert (err.strip() == AT_START) == ours, err
