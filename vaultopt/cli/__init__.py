"""Command line: ``vaultopt simulate | pole | optimise | compare | export | sweep``.

Parsing and printing only; the work is in workflows.py. Errors in the user's input end with one
line on stderr naming the file, the key and the problem, exit status 2, and nothing written.
"""
from __future__ import annotations

import argparse
import sys

from vaultopt._version import __version__
from vaultopt.cli import optimise as cli_optimise
from vaultopt.cli import report as cli_report
from vaultopt.cli import simulate as cli_simulate
from vaultopt.cli import sweep as cli_sweep
from vaultopt.cli.errors import UserError
from vaultopt.problem.validate import ProblemError
from vaultopt.results.store import ResultError

EXAMPLES = {
    "simulate": "example:\n  vaultopt simulate problems/reijne2016.toml --out results/reijne2016-handtuned",
    "pole": "example:\n  vaultopt pole --stiffness 2522 --length 4.57 --chord 4.113 --moment 200 --json",
    "optimise": "example:\n  vaultopt optimise problems/reijne2016.toml --out results/reijne2016",
    "compare": "example:\n  vaultopt compare results/reijne2016 results/reijne2016-handtuned --out results/compare",
    "export": "example:\n  vaultopt export results/reijne2016 --rate 100",
    "sweep": cli_sweep.EXAMPLE,
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="vaultopt", description="Pole-vault technique optimisation: elastica pole, "
        "two-segment athlete, direct collocation (CasADi/Ipopt).",
        epilog="example:\n  vaultopt optimise problems/reijne2016.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"vaultopt {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def add(name, help_):
        return sub.add_parser(name, help=help_, description=help_, epilog=EXAMPLES[name],
                              formatter_class=argparse.RawDescriptionHelpFormatter)

    for module in (cli_simulate, cli_optimise, cli_report, cli_sweep):  # each command in its module
        module.register(add)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    if not getattr(a, "command", None):
        parser.print_help()
        return 2
    try:
        return a.func(a)
    except (UserError, ProblemError, ResultError) as exc:
        print(f"vaultopt {a.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # pragma: no cover
        print("vaultopt: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
