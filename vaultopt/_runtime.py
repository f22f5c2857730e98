"""Process settings that must be in place before CasADi, numpy or scipy load their libraries.

One thread for OpenMP and the BLAS libraries (OpenBLAS in numpy/scipy and in CasADi's MUMPS,
MKL where present), unless the user has set them: the NLPs and vaults here are small, their
linear algebra gains nothing from threads, and on a shared machine threads fighting over few
cores made Ipopt's solves slower and their iteration counts differ from run to run
(docs/optimisation.md, "Thread control"). Imported first by ``vaultopt/__init__.py``;
``os.environ.setdefault`` keeps any value the user chose.
"""
from __future__ import annotations

import io
import os
import sys
import tempfile
import threading

#: environment variables read by the threaded libraries when they load
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

for _name in THREAD_VARIABLES:
    os.environ.setdefault(_name, "1")


class native_stderr:
    """Capture what C libraries write to file descriptor 2 during a call.

    SUNDIALS, through CasADi's IDAS interface, prints its error messages whatever the options
    ("At t = 0.45 and h = 1.4e-33, the corrector convergence failed …"), though the simulator
    handles every failed integrator call itself and says in words why a vault ended. CasADi's
    Python module sends its C++ error stream to ``sys.stderr``; C code may write to file
    descriptor 2 directly: both are captured. Used as ``with native_stderr() as cap: …``;
    afterwards ``cap.text`` is what was written. Nested and concurrent uses (threads) share one
    redirection, made by the first and undone by the last.
    """

    text = ""
    _lock = threading.Lock()
    _depth = 0
    _saved_fd = -1
    _file = None
    _pid = -1
    _stream = None
    _saved_stream = None

    @classmethod
    def active(cls) -> bool:
        """Whether a capture is in place (what is written now is kept by it)."""
        return cls._depth > 0

    @classmethod
    def write_to_terminal(cls, text: str) -> None:
        """Write ``text`` to the standard error the process had before any capture (file
        descriptor 2, or the descriptor a capture saved), for a process about to end without
        unwinding: what it writes to descriptor 2 inside a capture would be lost with it."""
        held = cls._lock.acquire(timeout=0.2)   # a capture being opened or closed: wait for it
        try:
            fd = cls._saved_fd if cls._depth > 0 and cls._saved_fd >= 0 else 2
            os.write(fd, text.encode())
        finally:
            if held:
                cls._lock.release()

    def __enter__(self):
        cls = type(self)
        with cls._lock:
            if cls._depth == 0:
                try:
                    sys.stderr.flush()
                except (AttributeError, ValueError, OSError):
                    pass
                if cls._file is None or cls._pid != os.getpid():   # one file per process
                    cls._pid = os.getpid()                          # (not a forked parent's)
                    cls._file = tempfile.TemporaryFile()
                    cls._stream = io.TextIOWrapper(os.fdopen(os.dup(cls._file.fileno()), "wb"),
                                                   write_through=True)
                cls._saved_fd = os.dup(2)
                os.dup2(cls._file.fileno(), 2)
                cls._saved_stream, sys.stderr = sys.stderr, cls._stream
            cls._depth += 1
            self._start = os.lseek(cls._file.fileno(), 0, os.SEEK_CUR)
        self.text = ""
        return self

    def __exit__(self, *exc):
        cls = type(self)
        with cls._lock:
            f = cls._file
            cls._stream.flush()
            end = os.lseek(f.fileno(), 0, os.SEEK_CUR)
            if end > self._start:
                self.text = os.pread(f.fileno(), end - self._start,
                                     self._start).decode(errors="replace")
            cls._depth -= 1
            if cls._depth == 0:
                sys.stderr, cls._saved_stream = cls._saved_stream, None
                os.dup2(cls._saved_fd, 2)
                os.close(cls._saved_fd)
                cls._saved_fd = -1
                os.ftruncate(f.fileno(), 0)
                os.lseek(f.fileno(), 0, os.SEEK_SET)
        return False
