"""The `heartlander` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .build import build_all


def _build(args: argparse.Namespace) -> None:
    for path in build_all(Path(args.out)):
        print(f"wrote {path}")


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="heartlander", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    build = commands.add_parser("build", help="build the FMUs into a folder")
    build.add_argument("--out", default="fmus", help="destination folder (default: fmus)")
    build.set_defaults(run=_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    try:
        args.run(args)
    except (RuntimeError, ValueError, OSError) as error:
        print(f"heartlander {args.command}: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
