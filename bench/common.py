"""Small timing helpers shared by the benchmarks.

The machine is shared and its speed drifts (up to 2x between runs), so a benchmark should
compare against its peer *in the same run*, interleaving the contenders, and report
medians. Typical use::

    from bench.common import interleaved, median, print_table, fmt_time

    samples = interleaved({"ours": lambda: ours(X), "peer": lambda: peer(X)}, repeats=7)
    ours_s, peer_s = median(samples["ours"]), median(samples["peer"])
    print_table(["case", "ours", "peer", "speed-up"],
                [["120x120", fmt_time(ours_s), fmt_time(peer_s), f"{peer_s / ours_s:.1f}x"]])
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "calls_for",
    "interleaved",
    "median",
    "fmt_time",
    "print_table",
    "matmul_gflops",
]


def calls_for(fn: Callable[[], object], target_s: float = 0.02, max_calls: int = 10_000) -> int:
    """How many back-to-back calls of ``fn`` take about ``target_s`` (at least 1).

    Calls ``fn`` once to time it, so call after any warm-up.
    """
    t0 = time.perf_counter()
    fn()
    one = time.perf_counter() - t0
    if one <= 0:
        return max_calls
    return int(min(max_calls, max(1, target_s // one)))


def interleaved(
    fns: dict[str, Callable[[], object]],
    *,
    repeats: int = 5,
    warmup: int = 1,
    inner: dict[str, int] | int | None = None,
) -> dict[str, list[float]]:
    """Time several functions round-robin; return seconds per call, per repeat.

    Parameters
    ----------
    fns : dict of name -> zero-argument callable
    repeats : int
        Rounds; in each round every function runs once (``inner`` calls), in turn, so a
        slow-down of the machine hits all contenders alike.
    warmup : int
        Untimed calls of each function first (JIT compilation, caches).
    inner : int or dict of name -> int, optional
        Calls per timed sample (for very short functions); default: about 20 ms worth,
        chosen after the warm-up by :func:`calls_for`.

    Returns
    -------
    dict of name -> list of float
        ``repeats`` samples of seconds per call.
    """
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    if inner is None:
        counts = {name: calls_for(fn) for name, fn in fns.items()}
    elif isinstance(inner, int):
        counts = dict.fromkeys(fns, inner)
    else:
        counts = {name: inner.get(name, 1) for name in fns}
    out: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            n = counts[name]
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out[name].append((time.perf_counter() - t0) / n)
    return out


def median(samples: Sequence[float]) -> float:
    """Median of timing samples."""
    return float(statistics.median(samples))


def fmt_time(seconds: float) -> str:
    """Human-readable duration: 12.3 us, 4.56 ms, 1.23 s."""
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.2f} s"


def print_table(
    headers: Sequence[str], rows: Sequence[Sequence[object]], *, title: str = ""
) -> None:
    """Print rows as a plain aligned text table (first column left, others right)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(headers))]

    def line(row: list[str]) -> str:
        parts = [row[0].ljust(widths[0])] + [
            c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)
        ]
        return "  ".join(parts)

    if title:
        print(title)
    print(line(cells[0]))
    print("  ".join("-" * w for w in widths))
    for row in cells[1:]:
        print(line(row))
    print()


def matmul_gflops(n: int = 1024, repeats: int = 5) -> float:
    """The machine's float64 matrix-product rate (GFLOP/s, median of ``repeats``).

    ``2 n^3`` flops per ``(n, n) @ (n, n)`` product, with numpy's BLAS and its default
    threads: the practical ceiling for kernels built on matrix products.
    """
    rng = np.random.default_rng(0)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, n))
    A @ B
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        A @ B
        times.append(time.perf_counter() - t0)
    return 2.0 * n**3 / median(times) / 1e9
