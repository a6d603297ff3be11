"""Live style preview: the first call (segmentation + synthesis) against later calls.

Builds the demo database the way ``app.services.demo`` does (``seed_demo`` then its
preparation job drained in this process: matching, blends with estimates, a first model) in
a temporary SQLite file, stores one input take of ``--seconds`` (the demo phrases of several
performers one after another, cut to length), then times
``app.services.previews.preview_transfer`` (the service behind ``POST /transfers/preview``)
for a sequence of targets: the first call segments the take and fills the cache, the others
only choose the blends (eq. 12) and synthesize. ``--repeat`` clears the cache and runs the
sequence again.

    .venv/bin/python -m bench.bench_preview [--seconds 20] [--targets 8] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import median, print_table


def long_demo_motion(seconds: float, fps: float = 30.0):
    """The demo phrases of performers 1, 2, ... one after another, cut to ``seconds``."""
    from app.demo.corpus import N_PERFORMERS, demo_corpus
    from app.motion.skeleton import Motion

    takes = demo_corpus(fps=fps, n_performers=N_PERFORMERS)
    n = int(round(seconds * fps))
    rot, tra, have = [], [], 0
    for take in takes * 4:
        rot.append(take.motion.rotations)
        tra.append(take.motion.translations)
        have += take.motion.n_frames
        if have >= n:
            break
    m = takes[0].motion
    return Motion(m.skeleton, m.frame_time, np.concatenate(rot)[:n], np.concatenate(tra)[:n])


def _targets(n: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(14)
    values = np.round(rng.uniform(-3, 3, size=(n, 3)) * 2) / 2  # the page's 0.5 steps
    return [dict(zip(("flow", "weight", "time"), map(float, v), strict=True)) for v in values]


def run(seconds: float, n_targets: int, repeat: int) -> dict:
    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.services.demo import seed_demo
    from app.services.previews import preview_cache, preview_transfer
    from app.services.takes import add_take_from_motion
    from app.settings import Settings
    from app.tables import User
    from worker.loop import drain

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'preview.db'}"
        migrate(url)
        engine = build_engine(url)
        factory = build_session_factory(engine)
        settings = Settings(environment="test", database_url=url, in_process_worker=False,
                            seed_demo=False, retrain_interval_s=0)  # fmt: skip
        t0 = time.perf_counter()
        with factory() as session:
            seeded = seed_demo(session)
        drain(factory, settings)
        prepare_s = time.perf_counter() - t0
        with factory() as session:
            take = add_take_from_motion(session, long_demo_motion(seconds), name="bench input",
                                        source="upload")  # fmt: skip
            requester = User(name="bench", role="admin")
            session.add(requester)
            session.commit()
            take_id, n_frames, requester_id = take.id, take.n_frames, requester.id
        rows, first, later = [], [], []
        for r in range(repeat):
            preview_cache().clear()
            for k, target in enumerate(_targets(n_targets)):
                with factory() as session:
                    requester = session.get(User, requester_id)
                    t = time.perf_counter()
                    out = preview_transfer(session, take_id=take_id, target=target,
                                           user=requester)
                    wall = time.perf_counter() - t
                timings = out["report"]["timings_s"]
                (later if out["segmentation_cached"] else first).append(wall)
                rows.append({
                    "round": r + 1, "call": k + 1, "cached": out["segmentation_cached"],
                    "target": f"{target['flow']:+.1f} {target['weight']:+.1f} "
                              f"{target['time']:+.1f}",
                    "wall_s": wall,
                    "segmentation_s": timings.get("segmentation", 0.0),
                    "snippets": len(out["report"]["snippets"]),
                    "json_kb": len(json.dumps(out["motion"])) / 1024,
                })  # fmt: skip
        engine.dispose()
    return {
        "seconds": seconds, "frames": n_frames, "fragments": seeded["fragments"],
        "prepare_s": prepare_s, "rows": rows,
        "first_median_s": median(first), "later_median_s": median(later),
        "later_max_s": max(later),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="input take length")
    parser.add_argument("--targets", type=int, default=8, help="targets per round")
    parser.add_argument("--repeat", type=int, default=2, help="rounds (cache cleared)")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("app").setLevel(logging.ERROR)  # the reach warnings of each target
    out = run(args.seconds, args.targets, args.repeat)
    print(f"demo database: {out['fragments']} fragments, prepared in {out['prepare_s']:.1f} s; "
          f"input {out['seconds']:g} s ({out['frames']} frames)")  # fmt: skip
    print_table(
        ["round", "call", "cached", "target", "wall s", "segmentation s", "snippets", "JSON KiB"],
        [[r["round"], r["call"], r["cached"], r["target"], f"{r['wall_s']:.3f}",
          f"{r['segmentation_s']:.3f}", r["snippets"], f"{r['json_kb']:.0f}"]
         for r in out["rows"]],
    )  # fmt: skip
    print(f"first call (segmentation + synthesis): median {out['first_median_s']:.3f} s; "
          f"later calls: median {out['later_median_s']:.3f} s, max {out['later_max_s']:.3f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
