"""Commands ``vaultopt compare`` and ``vaultopt export`` (registered by vaultopt.cli).

Parsing and printing only: the work is in compare.py, export.py, report.py and figures.py.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from vaultopt.cli.errors import UserError
from vaultopt.reporting import compare as cmp
from vaultopt.reporting import export as ex
from vaultopt.reporting.runs import load_runs
from vaultopt.results.store import check_out_dir
from vaultopt.results.writing import input_files

VECTOR_CHOICES = ("svg", "pdf", "none")


def _labels(a, n):
    if not a.labels:
        return None
    labels = [s.strip() for s in a.labels.split(",")]
    if len(labels) != n or not all(labels):
        raise UserError(f"--labels: expected {n} non-empty comma-separated labels "
                        f"(got {a.labels!r})")
    return labels


def _check_out(out: Path, force: bool, inputs):
    """The output-directory rule of every command (results.store.check_out_dir)."""
    check_out_dir(out, force, inputs=input_files(inputs))


def _vector(a):
    return None if a.vector == "none" else a.vector


def cmd_compare(a) -> int:
    if len(a.inputs) < 2:
        raise UserError("need at least two results (or problem files) to compare")
    out = Path(a.out) if a.out else None
    if out is not None:
        _check_out(out, a.force, a.inputs)
    runs = load_runs(a.inputs, _labels(a, len(a.inputs)))
    table = cmp.comparison_table(runs)
    print(cmp.compare_text(runs, table), end="")
    if out is not None:
        cmp.write_compare(runs, out, force=a.force, argv=sys.argv, vector=_vector(a))
        print(f"wrote {out}/ (comparison.csv, comparison.md, comparison.txt, figures/)")
    return 0


def cmd_export(a) -> int:
    if not (a.rate > 0) or a.rate > 10000:
        raise UserError(f"--rate: must be > 0 and <= 10000 Hz (got {a.rate:g})")
    runs = load_runs(a.results, _labels(a, len(a.results)))
    out = Path(a.out) if a.out else ex.default_out(runs[0])
    _check_out(out, a.force, a.results)
    t0 = time.perf_counter()

    def say(msg):
        if not a.quiet:
            print(f"  {msg} ...", file=sys.stderr, flush=True)

    ex.write_export(runs, out, force=a.force, argv=sys.argv, rate=a.rate,
                    robustness=not a.no_robustness, animation=not a.no_animation,
                    vector=_vector(a), progress=say)
    r = runs[0]
    h = r.peak_height_m
    peak = (f"peak {h:.3f} m" if math.isfinite(h) else
            "no peak height (the re-simulated vault gives none)")
    pts = r.decathlon_points
    print(f"{r.label}: {peak}, {'no' if pts is None else pts} decathlon points, "
          + (f"NOT a valid vault: {r.invalid_reason}" if r.closest_only
             else r.outcome.replace('_', ' '))
          + (f", NOT verified ({r.not_verified})" if r.not_verified else "")
          + (f", but it {r.breaks_limits}" if r.breaks_limits else ""))
    names = ", ".join(f"{ex.safe_name(x.label)}_technique.csv" for x in runs)
    print(f"wrote {out}/ (report.html, {names}, events, figures/"
          f"{', animation.gif' if not a.no_animation else ''}) in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


def register(add):
    s = add("compare", "compare results side by side: table, differences in words, overlay "
                       "figures")
    s.add_argument("inputs", nargs="+", metavar="RESULT",
                   help="result directories (or problem files, simulated on the fly); the "
                        "first is the one the differences are stated for")
    s.add_argument("--out", metavar="DIR", help="write comparison.csv/.md/.txt and figures/ "
                                                "here (default: print only)")
    s.add_argument("--labels", metavar="A,B,...", help="names of the inputs in tables and "
                                                       "figures (default: directory names)")
    s.add_argument("--vector", choices=VECTOR_CHOICES, default="svg",
                   help="vector format written beside each PNG (default svg)")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
    s.set_defaults(func=cmd_compare)

    s = add("export", "coach export: technique CSV per solution, phase events, one-page "
                      "report (HTML), figures, animation")
    s.add_argument("results", nargs="+", metavar="RESULT",
                   help="result directories (or problem files); the report describes the first "
                        "and compares it with the others and the problem's hand-tuned torques")
    s.add_argument("--out", metavar="DIR", help="output directory (default <RESULT>-export "
                                                "beside the first result)")
    s.add_argument("--rate", type=float, default=100.0, metavar="HZ",
                   help="sampling rate of the technique CSV (default 100 Hz)")
    s.add_argument("--labels", metavar="A,B,...", help="names of the inputs")
    s.add_argument("--vector", choices=VECTOR_CHOICES, default="svg",
                   help="vector format written beside each PNG (default svg)")
    s.add_argument("--no-robustness", action="store_true",
                   help="skip the re-simulations with ±5 %% / ±20 ms torques")
    s.add_argument("--no-animation", action="store_true", help="skip the animated GIF")
    s.add_argument("--quiet", action="store_true", help="no progress messages")
    s.add_argument("--force", action="store_true", help="replace an existing output directory")
    s.set_defaults(func=cmd_export)
