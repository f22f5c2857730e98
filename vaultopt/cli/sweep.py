"""`vaultopt sweep`: parsing, the progress bar and printing; the work is in solve/sweep.py,
results/sweep_store.py and reporting/sweep_report.py."""
from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

from vaultopt._interrupt import Interrupted, handle_signals
from vaultopt.cli.errors import UserError
from vaultopt.problem.keys import set_keys
from vaultopt.problem.parse import load_problem
from vaultopt.reporting.sweep_report import (n_limits_broken, near_best, range_edges, reason_of,
                                             sweep_to_dir)
from vaultopt.reporting.text import counted
from vaultopt.results.sweep_store import finished_points
from vaultopt.solve.sweep import (TECHNIQUE_ALIASES, TECHNIQUE_CHOICES, SweepError,
                                  default_workers, feasible, parse_vary)

EXAMPLE = ("examples:\n"
           "  vaultopt sweep problems/reijne2016.toml --vary pole.stiffness=2400:2650:3\n"
           "  vaultopt sweep problems/reijne2016.toml --vary pole.stiffness=2200:3200:11 "
           "--vary pole.length=4.3:5.0:8 --technique reoptimise --out out/pole-grid\n"
           "  vaultopt sweep problems/reijne2016.toml --vary takeoff.vx=-9.2:-8.2:6 "
           "--scheduler tcp://10.0.0.5:8786")


def register(add):
    s = add("sweep", "vary problem keys over a grid: the technique re-optimised at every point "
                     "and/or kept")
    s.add_argument("problem", help="problem file (TOML)")
    s.add_argument("--vary", action="append", metavar="KEY=START:STOP:N", required=True,
                   help="a numeric key of the problem in dotted form (pole.stiffness, "
                        "takeoff.vx, athlete.segments[1].mass, limits.work_fraction_max) and N "
                        "equally spaced values from START to STOP (or a list v1,v2,...); "
                        "several --vary make a grid")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="set a numeric key for the whole sweep (e.g. optimisation.max_iter=200)")
    s.add_argument("--technique", choices=list(TECHNIQUE_CHOICES), default="both",
                   type=lambda x: TECHNIQUE_ALIASES.get(x, x),
                   help="reoptimise: every point its own optimal torques; kept: the problem's "
                        "own torques re-simulated; both (default)")
    s.add_argument("--workers", type=int, metavar="N", default=None,
                   help=f"local worker processes (default: the cores, here {default_workers()}; "
                        "0: in this process)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster (e.g. tcp://host:8786) instead of "
                        "local processes (pip install 'vaultopt[dask]')")
    s.add_argument("--out", metavar="DIR", help="sweep directory (default results/<name>-sweep/); "
                                               "rerunning into it resumes")
    s.add_argument("--force", action="store_true",
                   help="start the sweep in DIR over (deletes DIR, only if it is a sweep)")
    s.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    s.add_argument("--diagnose", action="store_true",
                   help="for a point without a valid vault, also the least-work diagnosis of "
                        "optimise (the muscle work a valid vault would need; about doubles "
                        "the time of such a point)")
    s.set_defaults(func=cmd_sweep)


def _parse_set(items) -> dict:
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        key = key.strip()
        try:
            if not sep or not key:
                raise ValueError
            out[key] = float(val)
        except ValueError:
            raise UserError(f"--set {it!r}: expected KEY=VALUE with a number "
                            "(e.g. optimisation.max_iter=200)") from None
    return out


def cmd_sweep(a) -> int:
    prob = load_problem(a.problem)
    try:
        axes = [parse_vary(v) for v in a.vary]
    except SweepError as exc:
        raise UserError(f"--vary {exc}") from None
    if a.set:
        prob = set_keys(prob, _parse_set(a.set))
    if a.workers is not None and a.workers < 0:
        raise UserError(f"--workers: must be >= 0 (got {a.workers})")
    out = Path(a.out) if a.out else Path("results") / f"{prob.name}-sweep"
    bar = None

    def progress(row, n, total):
        nonlocal bar
        if a.quiet:
            return
        if bar is None:
            bar = tqdm(total=total, initial=n, unit="point", desc="sweep", file=sys.stderr,
                       dynamic_ncols=True, smoothing=0.1)
            if n:
                bar.write(f"resuming {out}: {n} of {total} points done", file=sys.stderr)
            return
        if total != bar.total:      # the second pass adds its points
            bar.total = total
            bar.refresh()
        if row is None:
            return
        keys = [ax.key for ax in axes]
        vals = ", ".join(f"{k}={row[k]:g}" for k in keys)
        if "second_pass" in row:
            bar.write(f"  {vals}  second pass: {row['second_pass']}", file=sys.stderr)
        else:
            h = row["peak_height_m"]
            nb = n_limits_broken(row)
            state = ("valid" if feasible(row) and not nb
                     else f"valid, breaks {counted(nb, 'limit')}" if feasible(row)
                     else reason_of(row))
            bar.write(f"  {vals}  {row['technique']:11s} {h:7.3f} m  {state}  "
                      f"({row['wall_s']:.1f} s)", file=sys.stderr)
        bar.update(1)

    try:
        with handle_signals():
            table, store = sweep_to_dir(prob, axes, out, technique=a.technique,
                                        workers=a.workers, scheduler=a.scheduler,
                                        force=a.force, argv=sys.argv, progress=progress,
                                        diagnose=a.diagnose)
    except Interrupted as exc:
        if bar is not None:
            bar.close()
            bar = None
        n = finished_points(out)
        print("vaultopt sweep: interrupted; " + (
            "nothing written" if n is None else
            f"no point had finished; {out}/ holds the sweep's definition (rerun the same "
            "command to start it)" if n == 0 else
            f"{n} finished point{'s' if n != 1 else ''} kept in {out}/ (rerun the same command "
            "to resume)"), file=sys.stderr)
        return exc.exit_status
    except SweepError as exc:
        raise UserError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    _report(table, prob, out)
    return 0


def _report(table, prob, out):
    c = table.counts()
    for t, n in c.items():
        # a point whose computation failed is not a point without a valid vault: said apart
        err = n["errors"]
        # a valid kept vault may break limits of the problem (its torques are the athlete's,
        # not optimised within them): said in the count
        beyond = sum(n_limits_broken(r) > 0 for r in table.of(t))
        print(f"{t}: {n['points']} points, {n['feasible']} valid "
              f"vault{'' if n['feasible'] == 1 else 's'}"
              + ((" (it breaks limits of the problem: summary.md)" if n["feasible"] == 1 else
                  f" ({beyond} of them break limits of the problem: summary.md)")
                 if beyond else "") + ", "
              f"{n['infeasible'] - err} without one (infeasible, or not proven: sweep.csv)"
              + (f", {err} not computed (the computation failed: sweep.csv; rerun into the "
                 "same --out to compute "
                 + ("it" if err == 1 else "them") + ")" if err else ""))
    best = table.best()
    if best is None:
        print("no point gives a valid vault")
    else:
        vals = ", ".join(f"{k} = {best[k]:g}" for k in table.keys)
        nb = n_limits_broken(best)
        print(f"best ({best['technique']}): {vals} -> peak CoM height "
              f"{best['peak_height_m']:.3f} m at x = {best['peak_x_m']:+.3f} m"
              + (f", a valid vault that breaks {counted(nb, 'limit')} of the problem "
                 "(summary.md)" if nb else ""))
        _, ranges = near_best(table)
        at = range_edges(table, ranges)
        print("within 5 cm of the best: " + ", ".join(
            f"{k} = {lo:g} only" if lo == hi else f"{k} in [{lo:g}, {hi:g}]"
            for k, (lo, hi) in ranges.items())
            + (" (reaching the grid's edge at " + ", ".join(f"{k} = {v:g}" for k, v in at)
               + ": it may go on beyond)" if at else ""))
    print(f"wrote {out}/ (sweep.csv, sweep.json, summary.md, figures/, points/)")
