"""``make fmus`` (``stewart-fmu build-fmus``): every FMU, the PythonFMU ones and then their native twins.

On top of both builds: a native twin takes its variables from its PythonFMU FMU's table and
its description from the built PythonFMU FMU.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fmpy.validation import validate_fmu

from stewart_fmu.fmu.build import build_fmu
from stewart_fmu.fmu.recipes import RECIPES
from stewart_fmu.native.build import VARIANTS, build_native


def main(argv: list[str] | None = None) -> int:
    """Build every FMU (or those named) into ``fmus/``; validate each with fmpy."""
    everything = [*RECIPES, *VARIANTS]
    parser = argparse.ArgumentParser(description="Build the stewart-fmu FMUs")
    parser.add_argument("names", nargs="*", help=f"FMUs to build: {', '.join(everything)} (default: all)")
    parser.add_argument("--out", type=Path, default=Path("fmus"), help="output folder (default: fmus)")
    args = parser.parse_args(argv)
    unknown = [name for name in args.names if name not in everything]
    if unknown:
        print(f"error: unknown FMU {unknown[0]!r}; allowed: {', '.join(everything)}", file=sys.stderr)
        return 2
    names = args.names or everything
    twins = [VARIANTS[name].twin.twin for name in names if name in VARIANTS]
    missing = [twin for twin in dict.fromkeys(twins) if twin not in names and not (args.out / f"{twin}.fmu").is_file()]
    names = [*missing, *names]  # a native twin's description comes from its PythonFMU FMU's
    for name in names:
        if name in VARIANTS:
            try:
                path = build_native(args.out / f"{VARIANTS[name].twin.twin}.fmu", args.out, name)
            except RuntimeError as error:
                print(f"warning: {name}.fmu not built: {error}", file=sys.stderr)
                continue
        else:
            path = build_fmu(RECIPES[name], args.out)
        problems = validate_fmu(str(path))
        if problems:
            print(f"error: {path} fails fmpy validation: {'; '.join(problems)}", file=sys.stderr)
            return 1
        print(f"built {path} (fmpy validate: no problems)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
