"""How choosing an expert's next item scales with the size of the project.

For each database (SQLite in a temporary directory; PostgreSQL in a temporary database on
``--admin-url``, dropped at the end) and each project size (``--items`` fragments generated
here, nine other experts who each rated ``--share`` of them, inserted through the ``labels``
triggers), the script times in one process and one session, interleaved, medians and 95th
percentiles of ``--repeats`` calls:

- *choose*: the choice of the next fresh item (:func:`app.services.label_queue.choose_fresh`,
  one statement walking the ``label_queue`` indexes), for an expert who has rated nothing
  and for one who rated ``--share`` of the items like the others, without scores (no
  active model) and with every item scored (random scores, as after a model activation);
- *scan (before)*: the statement it replaced, which ranked every item on every call (kept
  below as the peer, same tables, same session);
- *progress* (for both experts) and a whole *next_item* call (assignment written and
  committed);
- *score refresh*: writing every item's score (what a training job adds), once.

With ``--explain`` the PostgreSQL plan of the choice at the largest size is printed, to show
it reads the ``ix_label_queue_*`` indexes and no sequential scan of the items.

Run: ``.venv/bin/python -m bench.bench_next_item [--items 5000 20000 100000] [--databases
sqlite postgres] [--explain]``.
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from bench.common import fmt_time, interleaved, median, print_table  # noqa: E402

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
OTHER_EXPERTS = 9
LABELS_PER_ITEM = 3


def _scan_choice():
    """The choice as it was before ``label_queue``: every item ranked on each call (the
    peer). Same rules without information scores; O(items)."""
    from sqlalchemy import BigInteger, and_, bindparam, case, func, select

    from app.services import handout
    from app.services.label_queue import _HELD_BY_OTHERS, _LABELS_PER_ITEM, _USER
    from app.tables import Label, LabelAssignment, LabelCount

    items = handout._items_query(with_order=True).element.cte("items").prefix_with("MATERIALIZED")
    held = (
        select(LabelAssignment.item_key, func.count().label("n"))
        .where(*_HELD_BY_OTHERS).group_by(LabelAssignment.item_key).cte("held")
    )
    skipped = (
        select(LabelAssignment.item_key, func.max(LabelAssignment.skipped_at).label("at"))
        .where(LabelAssignment.annotator_id == _USER, LabelAssignment.skipped_at.is_not(None))
        .group_by(LabelAssignment.item_key).cte("skipped")
    )
    taken = func.coalesce(LabelCount.n, 0) + func.coalesce(held.c.n, 0)
    needs = taken < _LABELS_PER_ITEM
    own = select(Label.item_key).where(
        Label.annotator_id == _USER, Label.source == "expert",
        Label.is_repeat.is_(False),
    )
    ranked = (
        select(
            items.c.key, items.c.kind_order, items.c.number,
            case((skipped.c.at.is_not(None), 2), (needs, 0), else_=1).label("grp"),
            case((skipped.c.at.is_not(None), 0), (needs, -taken), else_=taken).label("within"),
            skipped.c.at.label("skipped_at"),
        )
        .select_from(items)
        .outerjoin(LabelCount, LabelCount.item_key == items.c.key)
        .outerjoin(held, held.c.item_key == items.c.key)
        .outerjoin(skipped, skipped.c.item_key == items.c.key)
        .where(items.c.key.not_in(own))
        .cte("ranked").prefix_with("MATERIALIZED")
    )
    best = (
        select(ranked.c.grp, ranked.c.within, ranked.c.skipped_at)
        .order_by(ranked.c.grp, ranked.c.within, ranked.c.skipped_at).limit(1).cte("best")
    )
    tied = (
        select(ranked.c.key, ranked.c.kind_order, ranked.c.number)
        .join(best, and_(ranked.c.grp == best.c.grp, ranked.c.within == best.c.within,
                         ranked.c.skipped_at.is_not_distinct_from(best.c.skipped_at)))
        .cte("tied")
    )
    spread = bindparam("spread", type_=BigInteger)
    position = select(spread % func.coalesce(func.nullif(func.count(), 0), 1)).select_from(
        tied).scalar_subquery()
    return select(tied.c.key).order_by(tied.c.kind_order, tied.c.number).limit(1).offset(position)


def _seed(session, n_items: int, share: float):
    import sqlalchemy as sa

    from app.services.project import get_project_settings, update_project_settings
    from app.services.takes import create_take
    from app.services.users import create_user
    from app.tables import Fragment, Label
    from app.tables.labels import item_key
    from tests.factories import tiny_bvh

    get_project_settings(session)
    update_project_settings(session, {"labels_per_item": LABELS_PER_ITEM, "repeat_share": 0.0})
    fresh = create_user(session, "bench-fresh", "expert", secret="", with_token=False)[0]
    busy = create_user(session, "bench-busy", "expert", secret="", with_token=False)[0]
    others = [create_user(session, f"bench-o{i}", "expert", secret="", with_token=False)[0]
              for i in range(OTHER_EXPERTS)]
    take = create_take(session, tiny_bvh(120).encode(), name="bench")
    for start in range(0, n_items, 20_000):
        session.execute(sa.insert(Fragment), [
            {"take_id": take.id, "start": 0, "end": 20, "action": f"a{i % 5}", "cluster": i % 5}
            for i in range(start, min(n_items, start + 20_000))
        ])
    ids = list(session.scalars(sa.select(Fragment.id)))
    n_labels = 0
    for u in [*others, busy]:
        rows = [
            {"annotator_id": u.id, "item_key": item_key("fragment", f), "fragment_id": f,
             "flow": 0.0, "weight": 0.0, "time": 0.0, "source": "expert", "is_repeat": False}
            for f in random.Random(u.id).sample(ids, int(share * len(ids)))
        ]
        session.execute(sa.insert(Label), rows)
        n_labels += len(rows)
    session.commit()
    return fresh, busy, n_labels


def _measure(url: str, n_items: int, share: float, repeats: int, explain: bool) -> list[str]:
    import sqlalchemy as sa

    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.services import handout
    from app.services import label_queue as queue
    from app.tables import LabelAssignment
    from app.tables.labels import LabelQueueItem

    migrate(url)
    engine = build_engine(url)
    try:
        with build_session_factory(engine)() as session:
            t0 = time.perf_counter()
            fresh, busy, n_labels = _seed(session, n_items, share)
            seeded_s = time.perf_counter() - t0
            _analyze(engine)
            scan = _scan_choice()

            def run_scan(user):
                session.connection().scalar(scan, {
                    "user_id": user.id, "since": handout._held_since(),
                    "labels_per_item": LABELS_PER_ITEM, "spread": queue.expert_start(user.id),
                })
                session.commit()

            def choose(user):
                handout._choose_fresh(session, user.id, LABELS_PER_ITEM)
                session.commit()

            def progress(user):
                handout.progress_for(session, user.id)
                session.commit()

            def whole_next_item():
                handout.next_item(session, fresh)
                session.execute(sa.delete(LabelAssignment))  # the next call chooses again
                session.commit()

            unscored = interleaved({
                "fresh": lambda: choose(fresh), "busy": lambda: choose(busy),
                "scan": lambda: run_scan(fresh), "progress": lambda: progress(fresh),
                "progress busy": lambda: progress(busy), "next": whole_next_item,
            }, repeats=repeats, warmup=2)
            # every item scored, as after a model is activated: the job's write, timed
            keys = list(session.scalars(sa.select(LabelQueueItem.item_key)))
            rng = random.Random(0)
            t0 = time.perf_counter()
            queue._store_scores(session, {k: rng.random() for k in keys})
            session.commit()
            refresh_s = time.perf_counter() - t0
            _analyze(engine)
            scored = interleaved({
                "fresh": lambda: choose(fresh), "busy": lambda: choose(busy),
            }, repeats=repeats, warmup=2)
            if explain and engine.dialect.name == "postgresql":
                _print_plan(session, fresh.id)
    finally:
        engine.dispose()
    m = {k: median(v) for k, v in unscored.items()}
    s = {k: median(v) for k, v in scored.items()}
    medians = [
        f"{n_items:,}", f"{n_labels:,}", fmt_time(m["fresh"]), fmt_time(m["busy"]),
        fmt_time(s["fresh"]), fmt_time(s["busy"]), fmt_time(m["scan"]),
        fmt_time(m["progress"]), fmt_time(m["progress busy"]), fmt_time(m["next"]),
        f"{refresh_s:.2f} s",
        f"{seeded_s:.0f} s",
    ]
    p95 = [
        f"{n_items:,}", f"{n_labels:,}", *(fmt_time(_p95(v)) for v in (
            unscored["fresh"], unscored["busy"], scored["fresh"], scored["busy"],
            unscored["scan"], unscored["next"],
        )),
    ]
    return medians, p95


def _p95(samples) -> float:
    return float(np.percentile(np.asarray(samples), 95))


def _analyze(engine) -> None:
    """Statistics and (PostgreSQL) dead rows cleared, as autovacuum leaves a live database:
    the bulk seeding rewrote every queue row once per label."""
    with engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
        conn.exec_driver_sql("VACUUM ANALYZE" if engine.dialect.name == "postgresql"
                             else "ANALYZE")


def _print_plan(session, user_id: int) -> None:
    from app.services import handout
    from app.services.label_queue import _CHOOSE_FRESH, expert_start

    compiled = _CHOOSE_FRESH.compile(
        dialect=session.get_bind().dialect, compile_kwargs={"render_postcompile": True}
    )
    params = dict(compiled.params)
    params.update(user_id=user_id, since=handout._held_since(), labels_per_item=LABELS_PER_ITEM,
                  start=expert_start(user_id))
    plan = session.connection().exec_driver_sql(
        "EXPLAIN (ANALYZE, COSTS OFF, TIMING OFF, SUMMARY ON) " + str(compiled), params
    ).scalars().all()
    session.rollback()
    print("\nPostgreSQL plan of the choice (EXPLAIN ANALYZE, largest size, custom plan):")
    for line in plan:
        print("   ", line)
    _plan_summary(plan)
    # the generic plan the service uses (plan_cache_mode = force_generic_plan)
    from sqlalchemy.dialects import postgresql

    numbered = _CHOOSE_FRESH.compile(dialect=postgresql.psycopg.dialect(
        paramstyle="numeric_dollar"), compile_kwargs={"render_postcompile": True})
    values = {**dict(numbered.params), **params}
    conn = session.connection()
    conn.exec_driver_sql("SET LOCAL plan_cache_mode = force_generic_plan")
    conn.exec_driver_sql(f"PREPARE bench_choose AS {numbered}")
    args = ", ".join(_literal(values[name]) for name in numbered.positiontup)
    generic = conn.exec_driver_sql(
        f"EXPLAIN (ANALYZE, COSTS OFF, TIMING OFF, SUMMARY ON) EXECUTE bench_choose({args})"
    ).scalars().all()
    session.rollback()
    print("\nthe generic plan (as the service runs it), index lines only:")
    for line in generic:
        if "label_queue" in line or "Time" in line:
            print("   ", line)
    _plan_summary(generic)


def _literal(value) -> str:
    if hasattr(value, "isoformat"):
        return f"'{value.isoformat()}'::timestamptz"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return repr(value)


def _plan_summary(plan: list[str]) -> None:
    seq = [line for line in plan if "Seq Scan on label_queue" in line]
    walks = [line.strip() for line in plan if "Index Scan using ix_label_queue" in line]
    print(f"    -> index walks of label_queue: {len(walks)}, sequential scans: {len(seq)}\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_next_item",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--items", type=int, nargs="+", default=[5000, 20000, 100000])
    parser.add_argument("--share", type=float, default=0.6,
                        help="share of the items each other expert (and the busy one) rated")
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgres"],
                        choices=["sqlite", "postgres"])
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL)
    parser.add_argument("--explain", action="store_true",
                        help="print the PostgreSQL plan of the choice at the largest size")
    args = parser.parse_args(argv)
    table, tails = [], []
    for db in args.databases:
        for n in args.items:
            explain = args.explain and n == max(args.items)
            if db == "sqlite":
                with tempfile.TemporaryDirectory(prefix="ms-bench-") as tmp:
                    row, tail = _measure(f"sqlite:///{tmp}/b.db", n, args.share, args.repeats,
                                         False)
            else:
                from tests.dbfixtures import create_postgres_database, drop_postgres_database

                url = create_postgres_database(args.admin_url)
                try:
                    row, tail = _measure(url, n, args.share, args.repeats, explain)
                finally:
                    drop_postgres_database(args.admin_url, url)
            table.append([db, *row])
            tails.append([db, *tail])
            print(f"  {db} {n} items done", flush=True)
    print_table(
        ["database", "items", "labels", "choose: fresh", "busy", "scored: fresh", "busy",
         "scan (before)", "progress: fresh", "busy", "next_item (all)", "score refresh",
         "seeding"],
        table,
        title=(f"next item, medians; {OTHER_EXPERTS} other experts and the busy one rated "
               f"{args.share:.0%} each, labels_per_item {LABELS_PER_ITEM}"),
    )
    print_table(
        ["database", "items", "labels", "choose: fresh", "busy", "scored: fresh", "busy",
         "scan (before)", "next_item (all)"],
        tails,
        title=f"the same calls, 95th percentiles of {args.repeats} (target: choice < 5 ms)",
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
