"""Command line: ``hm440 <command>``.

Commands available now: ``tables`` (print the physics-core comparison) and
``reproduce --out DIR`` (write what is reproduced so far into DIR/report.md).
The build/simulate/reference/report commands of DESIGN.md 4 come with the
issues that add the FMUs, the master and the reference runs.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

from . import __version__
from .core_tables import markdown
from .params import DEFAULT


def _reproduce(args) -> int:
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"[1/1] physics core: gear ratios, inertias, coefficients, engine curve", flush=True)
    text = ("# HM440 reproduction report\n\n"
            f"hm440 {__version__}.  Stage: physics core (thesis chapter 2).  The open-loop\n"
            "and closed-loop runs are not part of this build yet.\n\n"
            "## Physics core against the thesis\n\n" + markdown(DEFAULT))
    (out / "report.md").write_text(text)
    print(text)
    print(f"wrote {out / 'report.md'}")
    return 0


def _tables(args) -> int:
    print(markdown(DEFAULT))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hm440", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"hm440 {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("reproduce", help="write the reproduction report into a folder")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_reproduce)
    p = sub.add_parser("tables", help="print the physics-core comparison with the thesis")
    p.set_defaults(func=_tables)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
