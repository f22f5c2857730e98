"""Process settings that must be in place before CasADi, numpy or scipy load their libraries.

One thread for OpenMP and the BLAS libraries (OpenBLAS in numpy/scipy and in CasADi's MUMPS,
MKL where present), unless the user has set them: the NLPs and vaults here are small, their
linear algebra gains nothing from threads, and on a shared machine threads fighting over few
cores made Ipopt's solves slower and their iteration counts differ from run to run
(docs/optimisation.md, "Thread control"). Imported first by ``vaultopt/__init__.py``;
``os.environ.setdefault`` keeps any value the user chose.
"""
from __future__ import annotations

import os

#: environment variables read by the threaded libraries when they load
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

for _name in THREAD_VARIABLES:
    os.environ.setdefault(_name, "1")
