"""Importing a motion library: files/s against the one-by-one upload path, peak memory
against the library's size, and a resumed run.

The bench generates its library in a temporary directory: ``--files`` (10,000) small BVH
files cut from the Bandai Namco takes in ``/work/shared/data`` (24 takes, each perturbed by
noise on every channel and a random time warp, written with :func:`app.motion.bvh.dumps`,
then cut into windows of 20-40 frames; 22 joints, about 34 kB a file), 100 files per
sub-directory, named ``dataset-1_<action>_<style>_<n>.bvh``; one file in 200 is truncated
(a bad file the import must list and skip). The first ``--small`` (1,000) files, hard-linked
into a second directory, form the small library.

*Interleaved* (one process, one fresh database per contender): each 100-file
sub-directory of the small library goes through every contender in turn, the order rotating
from one directory to the next, so the machine's drift hits all alike; times are summed:

- *import*: :func:`app.services.library.import_library`, no action rule (a take and its
  ``library_files`` row per file: the peer's work plus the index);
- *import + actions*: the same with ``--action-regex 'dataset-1_(?P<action>[a-z-]+)_'``
  (a whole-take fragment and its Effort estimate per file besides);
- *create_take (peer)*: the files read and stored one by one through
  :func:`app.services.takes.create_take`, one commit each (the ``POST /takes`` path).

*Own process* (SQLite, and PostgreSQL with ``--postgres-big``): *import + actions* of the
small and of the whole library, each in a fresh process on a fresh database, after a
one-file import into a scratch database (modules loaded, kernels compiled), reporting the
highest RSS (sampled every 5 ms) above the RSS just before the import; then a second import
of the whole library on the same database (*resumed*: every file read, hashed, found in the
index and skipped). Memory must not grow with the number of files.

Takes about 8 minutes on the shared two-core machine (``--postgres`` adds about 2).

Run: ``.venv/bin/python -m bench.bench_import [--files 10000] [--small 1000] [--postgres]
[--postgres-big]``.

Measured on this machine (2 shared cores, load average 5-6 from other work; its speed
drifted about 3x during the run, so compare rows of one block, not across blocks), one run::

    run                                               files     time  files/s  peak RSS above start
    -----------------------------------------------  ------  -------  -------  --------------------
    SQLite: import, interleaved                       1,000    9.0 s      111
    SQLite: import + actions, interleaved             1,000   13.5 s       74
    SQLite: create_take (peer), interleaved           1,000    9.1 s      110
    SQLite: import + actions, own process             1,000   14.5 s       69                  5 MB
    SQLite: import + actions, own process            10,000  253.8 s       39                  7 MB
    SQLite: resumed (all imported), own process      10,000    3.0 s    3,329                  2 MB
    PostgreSQL: import, interleaved                   1,000   22.8 s       44
    PostgreSQL: import + actions, interleaved         1,000   34.3 s       29
    PostgreSQL: create_take (peer), interleaved       1,000   25.7 s       39
    PostgreSQL: import + actions, own process         1,000   43.1 s       23                  3 MB
    PostgreSQL: import + actions, own process        10,000  323.5 s       31                  5 MB
    PostgreSQL: resumed (all imported), own process  10,000    3.3 s    3,018                  2 MB

(995 / 9,950 files imported, 5 / 50 truncated ones listed as failed, in every run.) The import
is as fast as the one-by-one path on SQLite (1.01x; 1.07x in an earlier run) and 1.13x faster
on PostgreSQL (1.40x earlier), where a commit per file costs a round trip: the work is mostly
the parse (about 60 % of a takes-only import's time in a profile, 40 % with actions) and the
take's motion archive, which both paths share. Actions add a fragment and its Effort estimate
per file (+50 %). Memory stays within 2 MB from 1,000 to 10,000 files (one batch of 50 motions
is held at a time); the 10,000-file rate is lower than the 1,000-file one because the machine
was busier then, not because of the size (an earlier run: 47 files/s at 10,000, 20 at 1,000). A
second run of the same library skips every file after reading and hashing it: 3.0 s instead of
254 s.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from bench.common import print_table  # noqa: E402

DATA = REPO_ROOT.parent / "shared" / "data" / "bandai-namco-1" / "data"
DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
ACTION_REGEX = r"dataset-1_(?P<action>[a-z-]+)_"
FILES_PER_DIR = 100
BAD_EVERY = 200
BASE_TAKES = 24
CUT_FRAMES = (20, 40)
RSS_SAMPLE_S = 0.005


# --------------------------------------------------------------------------- the library


def _bases(rng) -> list[tuple[str, str, list[str]]]:
    """``(name stem, header text, frame lines)`` of perturbed, time-warped Bandai takes."""
    import numpy as np

    from app.motion import bvh
    from app.motion.skeleton import Motion

    paths = sorted(DATA.glob("dataset-1_*.bvh"))
    if not paths:
        raise SystemExit(f"no Bandai takes in {DATA}")
    picks = [paths[i] for i in rng.choice(len(paths), size=min(BASE_TAKES, len(paths)),
                                          replace=False)]
    out = []
    for path in picks:
        m = bvh.parse(path.read_text(encoding="utf-8"))
        n = m.n_frames
        warp = np.clip(np.cumsum(rng.uniform(0.7, 1.3, n)), 0, n - 1)  # a random time warp
        idx = np.unique(np.round(warp * (n - 1) / max(warp[-1], 1)).astype(int))
        rot = m.rotations[idx] + rng.normal(0, 0.01, m.rotations[idx].shape)
        tr = m.translations[idx] + rng.normal(0, 0.2, m.translations[idx].shape)
        text = bvh.dumps(Motion(m.skeleton, m.frame_time, rot, tr), precision=4)
        head, _, frames = text.partition("MOTION\n")
        lines = frames.splitlines()[2:]  # after Frames: and Frame Time:
        frame_time = frames.splitlines()[1]
        out.append((path.stem.rsplit("_", 1)[0], head + "MOTION\n{frames}\n" + frame_time
                    + "\n", lines))
    return out


def generate_library(root: Path, n_files: int, seed: int = 0) -> float:
    """Write ``n_files`` BVH files below ``root``; returns the seconds it took."""
    import numpy as np

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    bases = _bases(rng)
    for i in range(n_files):
        stem, head, lines = bases[i % len(bases)]
        length = int(rng.integers(CUT_FRAMES[0], CUT_FRAMES[1] + 1))
        start = int(rng.integers(0, max(1, len(lines) - length)))
        cut = lines[start:start + length]
        text = head.replace("{frames}", f"Frames: {len(cut)}") + "\n".join(cut) + "\n"
        if i % BAD_EVERY == BAD_EVERY - 1:
            text = text[: len(text) * 2 // 3]  # truncated mid-frame
        folder = root / f"part{i // FILES_PER_DIR:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{stem}_{i:05d}.bvh").write_text(text, encoding="utf-8")
    return time.perf_counter() - t0


def link_subset(src: Path, dst: Path, n_files: int) -> None:
    """The first ``n_files`` files of ``src`` as ``dst`` (hard links, same layout)."""
    for k in range((n_files + FILES_PER_DIR - 1) // FILES_PER_DIR):
        (dst / f"part{k:03d}").mkdir(parents=True)
        for path in sorted((src / f"part{k:03d}").iterdir()):
            os.link(path, dst / path.parent.name / path.name)


# --------------------------------------------------------------------------- one process


def _open(url: str):
    from app.db import build_engine, build_session_factory
    from app.migrate import migrate

    migrate(url)
    engine = build_engine(url)
    return engine, build_session_factory(engine)()


def _limits() -> dict:
    from app.services import library
    from app.settings import Settings

    return library.parse_limits(
        Settings(database_url="sqlite://", environment="test", secret_key="b" * 40,
                 seed_demo=False)
    )


def _one_by_one(session, root: Path, limits: dict) -> dict:
    """The peer: every file through ``create_take`` (one commit per file)."""
    from app.errors import AppError
    from app.motion.errors import MotionError
    from app.services import library, takes

    stored = failed = 0
    for rel in library.iter_bvh_files(root):
        try:
            takes.create_take(session, (root / rel).read_bytes(), filename=rel, **limits)
            stored += 1
        except (MotionError, AppError):  # a bad file, as the import counts it
            session.rollback()
            failed += 1
    return {"imported": stored, "skipped": 0, "failed": failed}


def _import(session, root: Path, limits: dict, regex: str | None) -> dict:
    from app.services import library

    r = library.import_library(session, root, rule=library.ActionRule.build(action_regex=regex),
                               limits=limits)
    return {"imported": r.imported, "skipped": r.skipped, "failed": r.failed}


def interleaved_parts(small: Path, urls: dict[str, str]) -> dict[str, dict]:
    """The small library's sub-directories (100 files each) through every contender in
    turn, the order rotating per directory, each contender on its own database; seconds
    and counts summed over the directories."""
    limits = _limits()
    runs = {
        "import": lambda s, d: _import(s, d, limits, None),
        "import + actions": lambda s, d: _import(s, d, limits, ACTION_REGEX),
        "create_take (peer)": lambda s, d: _one_by_one(s, d, limits),
    }
    opened = {name: _open(urls[name]) for name in runs}
    totals = {name: {"seconds": 0.0, "imported": 0, "skipped": 0, "failed": 0} for name in runs}
    names = list(runs)
    for k, part in enumerate(sorted(small.iterdir())):
        order = names[k % len(names):] + names[: k % len(names)]
        for name in order:
            t0 = time.perf_counter()
            counts = runs[name](opened[name][1], part)
            totals[name]["seconds"] += time.perf_counter() - t0
            for key, value in counts.items():
                totals[name][key] += value
    for engine, session in opened.values():
        session.close()
        engine.dispose()
    return totals


# --------------------------------------------------------------------------- a child run


def _rss_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * (os.sysconf("SC_PAGE_SIZE") // 1024)


class RssPeak(threading.Thread):
    """The highest RSS of this process while running, sampled every ``RSS_SAMPLE_S``."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak_kb = _rss_kb()
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.wait(RSS_SAMPLE_S):
            self.peak_kb = max(self.peak_kb, _rss_kb())

    def stop(self) -> int:
        self.done.set()
        self.join()
        return max(self.peak_kb, _rss_kb())


def child(directory: str, url: str, warmup_dir: str) -> dict:
    """One import with actions in this (fresh) process: seconds, counts, and the peak RSS
    above the RSS just before it started. A one-file import into a scratch database first
    loads the modules and compiles the kernels the import uses, so they are not counted."""
    limits = _limits()
    scratch = Path(warmup_dir)
    engine, session = _open(f"sqlite:///{scratch / 'warmup.db'}")
    _import(session, scratch / "files", limits, ACTION_REGEX)
    session.close()
    engine.dispose()
    engine, session = _open(url)
    gc.collect()
    before = _rss_kb()
    sampler = RssPeak()
    sampler.start()
    t0 = time.perf_counter()
    counts = _import(session, Path(directory), limits, ACTION_REGEX)
    seconds = time.perf_counter() - t0
    peak = sampler.stop()
    session.close()
    engine.dispose()
    return {"seconds": seconds, "peak_rss_mb": (peak - before) / 1024, **counts}


def run_child(directory: Path, url: str) -> dict:
    with tempfile.TemporaryDirectory(prefix="motionstyle-bench-warmup-") as tmp:
        (Path(tmp) / "files").mkdir()
        first = next(iter(sorted(next(iter(sorted(directory.iterdir()))).iterdir())))
        shutil.copyfile(first, Path(tmp) / "files" / first.name)
        out = subprocess.run(
            [sys.executable, "-m", "bench.bench_import", "--child", str(directory), url, tmp],
            cwd=REPO_ROOT, capture_output=True, text=True, check=False,
        )
    if out.returncode != 0:
        raise SystemExit(f"child import failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- databases


class Databases:
    """Fresh database URLs: SQLite files in ``tmp``, or PostgreSQL databases (dropped)."""

    def __init__(self, tmp: Path, admin_url: str | None) -> None:
        self.tmp, self.admin_url, self.n, self.created = tmp, admin_url, 0, []

    def fresh(self) -> str:
        self.n += 1
        if self.admin_url is None:
            return f"sqlite:///{self.tmp / f'bench{self.n}.db'}"
        from tests.dbfixtures import create_postgres_database

        url = create_postgres_database(self.admin_url)
        self.created.append(url)
        return url

    def drop(self) -> None:
        from tests.dbfixtures import drop_postgres_database

        for url in self.created:
            drop_postgres_database(self.admin_url, url)


def _row(name: str, n: int, run: dict) -> list[str]:
    s = run["seconds"]
    mem = f"{run['peak_rss_mb']:.0f} MB" if "peak_rss_mb" in run else ""
    return [name, f"{n:,}", f"{s:.1f} s", f"{n / s:,.0f}", mem,
            f"{run['imported']:,} / {run['skipped']:,} / {run['failed']:,}"]


def bench(backend: str, dbs: Databases, big: Path, small: Path, args) -> list[list[str]]:
    names = ("import", "import + actions", "create_take (peer)")
    totals = interleaved_parts(small, {name: dbs.fresh() for name in names})
    rows = [_row(f"{backend}: {name}, interleaved", args.small, totals[name])
            for name in names]
    if not args.skip_big:
        rows.append(_row(f"{backend}: import + actions, own process", args.small,
                         run_child(small, dbs.fresh())))
        url = dbs.fresh()
        rows.append(_row(f"{backend}: import + actions, own process", args.files,
                         run_child(big, url)))
        rows.append(_row(f"{backend}: resumed (all imported), own process", args.files,
                         run_child(big, url)))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--files", type=int, default=10_000)
    parser.add_argument("--small", type=int, default=1_000)
    parser.add_argument("--postgres", action="store_true", help="also on PostgreSQL")
    parser.add_argument("--postgres-big", action="store_true",
                        help="the own-process runs on PostgreSQL too")
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL)
    parser.add_argument("--child", nargs=3, metavar=("DIR", "URL", "WARMUP"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(*args.child)))
        return 0
    with tempfile.TemporaryDirectory(prefix="motionstyle-bench-import-") as tmp:
        tmp_path = Path(tmp)
        big, small = tmp_path / "library", tmp_path / "small"
        gen_s = generate_library(big, args.files)
        link_subset(big, small, args.small)
        size_mb = sum(p.stat().st_size for p in big.rglob("*.bvh")) / 1e6
        print(f"generated {args.files:,} files ({size_mb:.0f} MB) in {gen_s:.0f} s", flush=True)
        args.skip_big = False
        rows = bench("SQLite", Databases(tmp_path, None), big, small, args)
        if args.postgres:
            dbs = Databases(tmp_path, args.admin_url)
            args.skip_big = not args.postgres_big
            try:
                rows += bench("PostgreSQL", dbs, big, small, args)
            finally:
                dbs.drop()
    print_table(["run", "files", "time", "files/s", "peak RSS above start",
                 "imported / skipped / failed"], rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
