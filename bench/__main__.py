"""Run the benchmarks: ``python -m bench [NAME ...] [--list]``.

Without names every ``bench/bench_*.py`` module is run in turn (alphabetical), calling its
``main([])`` (default arguments). ``NAME`` may be ``dtw`` or ``bench_dtw``. A module that
fails is reported and the others still run; the exit code is 1 if any failed.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
import traceback
from pathlib import Path


def discover() -> list[str]:
    """Module names ``bench_*`` in this package, sorted."""
    here = Path(__file__).resolve().parent
    return sorted(m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    parser.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args = parser.parse_args(argv)
    available = discover()
    if args.list:
        print("\n".join(available))
        return 0
    wanted = [n if n.startswith("bench_") else f"bench_{n}" for n in args.names] or available
    unknown = [n for n in wanted if n not in available]
    if unknown:
        parser.error(f"unknown benchmark(s): {', '.join(unknown)}; have {', '.join(available)}")
    failed = []
    for name in wanted:
        print(f"==== {name} ====", flush=True)
        t0 = time.perf_counter()
        try:
            rc = importlib.import_module(f"bench.{name}").main([])
        except Exception:  # noqa: BLE001 - report and carry on with the next benchmark
            traceback.print_exc()
            rc = 1
        print(
            f"==== {name}: {'ok' if not rc else f'exit {rc}'} in {time.perf_counter() - t0:.1f} s\n"
        )
        if rc:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
