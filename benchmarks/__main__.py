"""Run the usdface benchmarks and record their numbers.

    python -m benchmarks              # every benchmark
    python -m benchmarks timesamples  # only the named ones
    python -m benchmarks --quick      # smaller sizes, for a smoke run

Prints each benchmark's rows as they finish, then writes
``benchmarks/results.json`` and the table in ``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from .harness import HERE, Row, markdown_table, merge_results, write_outputs


def discover() -> list[str]:
    """Names of the benchmark modules, ``bench_<name>.py`` -> ``<name>``."""
    return sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"benchmarks to run (default: all of {', '.join(discover())})")
    parser.add_argument("--quick", action="store_true", help="smaller problem sizes (numbers not for the README)")
    parser.add_argument("--no-write", action="store_true", help="print only; leave results.json and README.md alone")
    args = parser.parse_args(argv)

    names = args.names or discover()
    unknown = sorted(set(names) - set(discover()))
    if unknown:
        parser.error(f"unknown benchmark(s): {', '.join(unknown)}")

    rows: list[Row] = []
    for name in names:
        module = importlib.import_module(f"benchmarks.bench_{name}")
        print(f"== {name}: {(module.__doc__ or '').strip().splitlines()[0]}", flush=True)
        start = time.perf_counter()
        produced = module.run(quick=args.quick)
        print(markdown_table(produced), flush=True)
        print(f"   ({time.perf_counter() - start:.1f} s)\n", flush=True)
        rows.extend(produced)

    if not args.no_write and not args.quick:
        write_outputs(merge_results(rows, names))
        print(f"wrote {HERE / 'results.json'} and the table in {HERE / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
