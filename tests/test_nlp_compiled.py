"""The compiled NLP cache (vaultopt/solve/nlp_cache.py): a structure's four functions compiled
by a detached gcc process, loaded by the next process with the same values and the same optimum;
a missing compiler, a failed compile, a corrupt library, an unwritable cache or a live lock are
notes, never errors; nothing is written outside the cache directory.

Every test runs in a temporary cache (``VAULTOPT_CACHE``) and waits for the compilers it started
(``nlp_cache.wait_background``), so none outlives the test run. The NLP is the reference problem
on 2 intervals: its C (~4 MB) compiles in ~5-15 s (gcc -O0; 14 s under load 2).
"""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from vaultopt.solve import nlp_cache
from vaultopt.solve.collocation import STRUCTURES, Transcription
from vaultopt.solve.optimise import _Run, _spec

from test_nlp_reuse import _guess, tiny


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A cache of its own; the working directory an empty folder (checked to stay so)."""
    monkeypatch.setenv("VAULTOPT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("VAULTOPT_NLP_CACHE", "1")
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "background")
    monkeypatch.setattr(nlp_cache, "STAGES", ("-O0",))    # -O1 of even mesh 2 takes ~1 min
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    STRUCTURES.clear()
    yield tmp_path / "cache"
    nlp_cache.wait_background(timeout=600)
    STRUCTURES.clear()
    assert not list(work.iterdir()), "files written into the working directory"
    assert {p.name for p in tmp_path.iterdir()} <= {"cache", "work"}


def _values(tr, w):
    nlp, f = tr.derivatives()
    lam = np.linspace(-1, 1, tr.g.shape[0])
    out = [np.asarray(x.full()) for x in nlp(w, tr.p)]
    out += [np.asarray(f["grad_f"](w, tr.p)[1].full()),
            np.asarray(f["jac_g"](w, tr.p)[1].full()),
            np.asarray(f["hess_lag"](w, tr.p, 0.5, lam).full())]
    return out


def test_compiled_library_gives_the_sx_values_and_optimum(cache):
    """The first process builds the SX functions and starts a background compiler, which waits
    for the process's end (lock file meanwhile; afterwards one library and nothing else in the
    cache); the next process
    loads the library: the same function values (1e-12) and the same optimum."""
    p = tiny(optimisation={"mesh_intervals": 2})
    tr = Transcription(_spec(p))
    w0 = _guess(tr, p)
    built = _values(tr, w0)
    assert tr.nlp_source == "built" and tr.cache_note == ""
    lib = nlp_cache.path_for(tr.key)
    assert nlp_cache.lock_path().exists() or lib.exists()      # compiling, in the background
    out = tr.solve(w0, max_iter=500, tol=p.optimisation.tol)
    # the compiler waits for the end of this process (here: wait_background) before it starts
    assert not lib.exists() and not list(cache.glob("*.so.tmp"))
    nlp_cache.wait_background(timeout=600)
    assert [f.name for f in cache.iterdir()] == [lib.name]

    STRUCTURES.clear()                                           # as a new process
    tr2 = Transcription(_spec(p))
    loaded = _values(tr2, w0)
    assert tr2.nlp_source == "compiled" and tr2.cache_note == ""
    for a, b in zip(built, loaded):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)
    out2 = tr2.solve(w0, max_iter=500, tol=p.optimisation.tol)
    assert out2["nlp"] == "compiled"
    assert (out2["status"], out2["iterations"]) == (out["status"], out["iterations"]), out
    assert out2["f"] == pytest.approx(out["f"], rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(out2["w"], out["w"], rtol=1e-6, atol=1e-6)
    # a refined (non-uniform) mesh is neither loaded nor compiled
    STRUCTURES.clear()
    Transcription(_spec(p, mesh=[0.3, 0.7])).derivatives()
    assert not nlp_cache._BACKGROUND
    assert [f.name for f in cache.iterdir()] == [lib.name]


def test_no_compiler_or_a_failed_compile_is_a_note(cache, monkeypatch):
    """No gcc: said in the solver log, the run goes on. A failing compiler (``wait`` mode): the
    reason in a .failed file, said by later runs, which do not compile again."""
    p = tiny(optimisation={"mesh_intervals": 2})
    monkeypatch.setenv("CC", "no-such-compiler-vaultopt")
    run = _Run(p, None, None, 3)
    tr = run.transcription(None)
    out = run.solve(tr, _guess(tr, p), "test")
    assert out["nlp"] == "built" and "no C compiler" in out["cache_note"]
    assert "no C compiler" in "".join(run.stderr)               # solver.log
    STRUCTURES.clear()
    monkeypatch.setenv("CC", "false")                            # exits 1
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "wait")
    tr = Transcription(_spec(p))
    tr.derivatives()
    assert "compiling the NLP failed" in tr.cache_note
    lib = nlp_cache.path_for(tr.key)
    assert lib.with_suffix(".failed").exists() and not lib.exists()
    assert not nlp_cache.lock_path().exists() and not list(cache.glob("*.c"))
    STRUCTURES.clear()
    tr = Transcription(_spec(p))
    nlp, fns = tr.derivatives()
    assert tr.nlp_source == "built" and "failed earlier" in tr.cache_note
    assert fns["jac_g"].size1_out(1) == tr.g.shape[0]
    assert nlp_cache.clear() == 0 and not list(cache.iterdir())


def test_corrupt_library_or_unwritable_cache_falls_back(cache, tmp_path, monkeypatch):
    """A library that cannot be loaded: the NLP built, the reason in the solver log. An
    unwritable cache directory: built, and said why."""
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "off")
    p = tiny(optimisation={"mesh_intervals": 2})
    tr = Transcription(_spec(p))
    lib = nlp_cache.path_for(tr.key)
    cache.mkdir()
    lib.write_bytes(b"not a shared library")
    STRUCTURES.clear()
    run = _Run(p, None, None, 3)
    tr = run.transcription(None)
    out = run.solve(tr, _guess(tr, p), "test")
    assert out["nlp"] == "built" and "not usable" in out["cache_note"]
    assert "not usable" in "".join(run.stderr)
    assert nlp_cache.clear() == 1
    blocker = tmp_path / "work" / "blocker"    # the cache "directory" is a file
    monkeypatch.setenv("VAULTOPT_CACHE", str(blocker / "sub"))
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "background")
    blocker.write_text("")
    STRUCTURES.clear()
    tr = Transcription(_spec(p))
    tr.derivatives()
    assert tr.nlp_source == "built" and "not compiled" in tr.cache_note
    blocker.unlink()


def test_a_live_lock_is_respected_and_a_stale_one_replaced(cache, monkeypatch):
    """Two runs never compile at once: a lock of a live process means someone else compiles;
    a lock whose process is gone is taken over."""
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "wait")
    monkeypatch.setenv("CC", "false")              # nothing is really compiled here
    p = tiny(optimisation={"mesh_intervals": 2})
    tr = Transcription(_spec(p))
    lock = nlp_cache.lock_path()
    cache.mkdir()
    lock.write_text(str(os.getpid()))              # alive
    tr.derivatives()
    assert tr.cache_note == "" and lock.exists() and not list(cache.glob("*.c"))
    lock.write_text("999999999")                   # no such process
    STRUCTURES.clear()
    tr = Transcription(_spec(p))
    tr.derivatives()
    assert "compiling the NLP failed" in tr.cache_note and not lock.exists()
    nlp_cache.clear()


def test_cache_keeps_the_most_recent_libraries(cache):
    """At most KEEP libraries, the least recently used removed first; leftovers of a dead
    compiler removed once they are older than a lock can be."""
    cache.mkdir()
    for i in range(nlp_cache.KEEP + 2):
        f = cache / f"nlp-{i:032d}.so"
        f.write_bytes(b"")
        os.utime(f, (1000.0 + i, 1000.0 + i))
    old = cache / "nlp_0_1.c"
    old.write_text("")
    os.utime(old, (1000.0, 1000.0))
    nlp_cache._prune(cache)
    left = sorted(f.name for f in cache.iterdir())
    assert left == [f"nlp-{i:032d}.so" for i in range(2, nlp_cache.KEEP + 2)]
    assert nlp_cache.clear() == nlp_cache.KEEP


def test_cache_off(cache, monkeypatch):
    """VAULTOPT_NLP_CACHE=0 (as in the rest of the test suite): nothing read or written."""
    monkeypatch.setenv("VAULTOPT_NLP_CACHE", "0")
    Transcription(_spec(tiny(optimisation={"mesh_intervals": 2}))).derivatives()
    assert not cache.exists() and not nlp_cache._BACKGROUND


def _fake_cc(tmp_path, fail_level=""):
    """A stand-in compiler: writes its optimisation level into the output file (the last
    argument); exits 1 at ``fail_level``."""
    cc = tmp_path / "fake-cc"
    cc.write_text("#!/bin/sh\n"
                  f'if [ "$1" = "{fail_level}" ]; then echo "cc1: out of memory" >&2; exit 1; fi\n'
                  'for a in "$@"; do out="$a"; done\n'
                  'echo "$1" > "$out"\n')
    cc.chmod(0o755)
    return str(cc)


def test_stages_replace_the_library_and_a_failed_later_stage_keeps_the_earlier(
        cache, tmp_path_factory):
    """-O0 first, renamed into place, then -O1 over it; -O1 failing leaves the -O0 library and
    no .failed note (the library works); -O0 failing is a failure (.failed, no library).
    Nothing else is left: no C, no temporary file, no lock."""
    cache.mkdir()
    for fail, content, failed in (("", "-O1", False), ("-O1", "-O0", False),
                                  ("-O0", None, True)):
        c, lib, lock = cache / "nlp_x_1.c", cache / "nlp-x.so", cache / "nlp-compiling.lock"
        c.write_text("int x;")
        lock.write_text("1")
        cc = _fake_cc(tmp_path_factory.mktemp("cc"), fail)
        why = nlp_cache.compile_library(cc, str(c), str(lib), str(lock), stages=("-O0", "-O1"))
        assert (why != "") == failed and lib.with_suffix(".failed").exists() == failed
        assert (lib.read_text().strip() if lib.exists() else None) == content
        assert sorted(p.name for p in cache.iterdir()) == (["nlp-x.failed"] if failed
                                                           else ["nlp-x.so"])
        if failed:
            assert "out of memory" in why
        nlp_cache.clear()
        for p in cache.iterdir():
            p.unlink()


def test_a_large_nlp_gets_the_first_stage_only(cache, tmp_path_factory, monkeypatch):
    """C larger than ``LATER_STAGE_MAX_BYTES`` is compiled at the first stage only (the elastic
    problem's 24-interval C ran -O1 for 15 min with 13 GB): the library is the -O0 one, no
    .failed note; at the limit both stages run."""
    cache.mkdir()
    for limit, content in ((5, "-O0"), (6, "-O1")):
        monkeypatch.setattr(nlp_cache, "LATER_STAGE_MAX_BYTES", limit)
        c, lib, lock = cache / "nlp_x_1.c", cache / "nlp-x.so", cache / "nlp-compiling.lock"
        c.write_text("int x;")                                         # 6 bytes
        lock.write_text("1")
        cc = _fake_cc(tmp_path_factory.mktemp("cc"), "")
        assert nlp_cache.compile_library(cc, str(c), str(lib), str(lock),
                                         stages=("-O0", "-O1")) == ""
        assert lib.read_text().strip() == content
        assert sorted(p.name for p in cache.iterdir()) == ["nlp-x.so"]
        nlp_cache.clear()
        for p in cache.iterdir():
            p.unlink()


def test_a_stopped_compiler_leaves_nothing_behind(cache):
    """The detached compiler stopped (SIGTERM) while it waits for its run's end: the C and the
    lock removed, exit status 128 + 15, no library."""
    cache.mkdir()
    c, lib, lock = cache / "nlp_x_1.c", cache / "nlp-x.so", cache / "nlp-compiling.lock"
    c.write_text("int x;")
    lock.write_text("1")
    proc = subprocess.Popen([sys.executable, "-m", "vaultopt.solve.nlp_cache", "gcc", str(c),
                             str(lib), str(lock)], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    end = time.monotonic() + 30
    while lock.read_text() != str(proc.pid) and time.monotonic() < end:
        time.sleep(0.05)                   # the lock is the compiler's: it is waiting
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 128 + signal.SIGTERM
    proc.stdin.close()
    assert not list(cache.iterdir())


def test_a_compile_in_the_run_is_not_counted_in_its_time_limit(cache, monkeypatch,
                                                               tmp_path_factory):
    """VAULTOPT_NLP_COMPILE=wait compiles in the run (here a stand-in compiler that takes 6 s
    and fails): the run's time limit of 6 s is not spent by it (without the exclusion its first
    solve, given half the limit, stops at its first iteration); the run converges. One mesh
    (no refinement): the refinements' own builds and solves took 7.9 s on a slow day and ran
    into the limit, which is not what this test is about."""
    from vaultopt.solve.optimise import optimise
    cc = tmp_path_factory.mktemp("cc") / "slow-cc"
    cc.write_text("#!/bin/sh\nsleep 6\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    monkeypatch.setenv("VAULTOPT_NLP_COMPILE", "wait")
    r = optimise(tiny(optimisation={"max_refinements": 0}), time_limit=6.0)
    assert r.stats["solves"][0]["build_time_s"] > 6.0
    assert r.converged and r.stats["cap"] is None, r.message
    nlp_cache.clear()


def test_a_compiler_stopped_while_compiling_stops_its_children(cache, tmp_path_factory):
    """SIGTERM while gcc runs: its whole process group is stopped (gcc's cc1 would otherwise
    go on), and the C, the temporary file and the lock are removed."""
    cache.mkdir()
    d = tmp_path_factory.mktemp("cc")
    pidfile = d / "child.pid"
    cc = d / "busy-cc"
    cc.write_text(f"#!/bin/sh\nsleep 120 &\necho $! > {pidfile}\nwait\n")
    cc.chmod(0o755)
    c, lib, lock = cache / "nlp_x_1.c", cache / "nlp-x.so", cache / "nlp-compiling.lock"
    c.write_text("int x;")
    lock.write_text("1")
    proc = subprocess.Popen([sys.executable, "-m", "vaultopt.solve.nlp_cache", str(cc), str(c),
                             str(lib), str(lock), "-O0"], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    proc.stdin.close()                     # its run has ended: it compiles at once
    end = time.monotonic() + 30
    while not (pidfile.exists() and pidfile.read_text().strip()) and time.monotonic() < end:
        time.sleep(0.05)
    child = int(pidfile.read_text())
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) == 128 + signal.SIGTERM
    assert _gone(child), "the compiler's child still runs"     # the "cc1"
    assert not list(cache.iterdir())


def _gone(pid, wait_s=5.0):
    """The process has ended (no such process, or a zombie not yet reaped by init)."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False
