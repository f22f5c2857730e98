"""Test session settings: the compiled NLP cache (``vaultopt/solve/nlp_cache.py``, on by default)
is off even if the developer's environment switches it on, so that the suite neither reads a
developer's cache nor starts background compilers (~1 min and ~3 GB each at mesh 12); the tests of
the cache switch it on in a temporary directory (tests/test_nlp_compiled.py) and wait for every
compiler they start."""
import os

os.environ["VAULTOPT_NLP_CACHE"] = "0"
