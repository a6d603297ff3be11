"""How choosing an expert's next item scales with the size of the project.

For each database (SQLite in a temporary directory; PostgreSQL in a temporary database on
``--admin-url``, dropped at the end) and each project size (``--items`` fragments, nine
other experts who each rated ``--share`` of them), the script times, in one process and
one session: the choice of the next fresh item (`app.services.labels._choose_fresh`, one
statement), the expert's progress, a whole ``next_item`` call (assignment written and
committed), and next to them the statement the ``label_counts`` table (kept by triggers)
saves: counting every first rating per item. Medians of ``--repeats`` calls.

Run: ``.venv/bin/python -m bench.bench_next_item [--items 500 5000] [--databases sqlite
postgres]``.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO_ROOT))

from bench.common import fmt_time, print_table  # noqa: E402

DEFAULT_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
OTHER_EXPERTS = 9


def _median_s(fn, repeats: int) -> float:
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _measure(url: str, n_items: int, share: float, repeats: int) -> list[str]:
    import sqlalchemy as sa

    from app.db import build_engine, build_session_factory
    from app.migrate import migrate
    from app.models import Fragment, Label, LabelAssignment
    from app.models.labels import item_key
    from app.services import labels as svc
    from app.services.project import get_project_settings
    from app.services.takes import create_take
    from app.services.users import create_user
    from tests.factories import tiny_bvh

    migrate(url)
    engine = build_engine(url)
    try:
        with build_session_factory(engine)() as session:
            get_project_settings(session)
            me = create_user(session, "bench-me", "expert", secret="", with_token=False)[0]
            others = [create_user(session, f"bench-o{i}", "expert", secret="", with_token=False)[0]
                      for i in range(OTHER_EXPERTS)]
            take = create_take(session, tiny_bvh(120).encode(), name="bench")
            session.execute(sa.insert(Fragment), [
                {"take_id": take.id, "start": 0, "end": 20, "action": f"a{i % 5}",
                 "cluster": i % 5} for i in range(n_items)
            ])
            ids = list(session.scalars(sa.select(Fragment.id)))
            rows = [
                {"annotator_id": u.id, "item_key": item_key("fragment", f), "fragment_id": f,
                 "flow": 0.0, "weight": 0.0, "time": 0.0, "source": "expert",
                 "is_repeat": False}
                for u in others for f in random.Random(u.id).sample(ids, int(share * len(ids)))
            ]
            session.execute(sa.insert(Label), rows)
            session.commit()
            count_all = (
                sa.select(Label.item_key, sa.func.count())
                .where(Label.source == "expert", Label.is_repeat.is_(False))
                .group_by(Label.item_key)
            )

            def whole_next_item():
                svc.next_item(session, me)
                session.execute(sa.delete(LabelAssignment))  # the next call chooses again
                session.commit()

            def choose():
                svc._choose_fresh(session, me.id, 3)
                session.commit()

            def progress():
                svc.progress_for(session, me.id)
                session.commit()

            def counting():
                session.execute(count_all).all()
                session.commit()

            times = [_median_s(f, repeats) for f in (choose, progress, whole_next_item, counting)]
    finally:
        engine.dispose()
    return [f"{n_items}", f"{len(rows)}", *(fmt_time(t) for t in times)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bench.bench_next_item",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--items", type=int, nargs="+", default=[500, 5000])
    parser.add_argument("--share", type=float, default=0.6,
                        help="share of the items each other expert rated")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgres"],
                        choices=["sqlite", "postgres"])
    parser.add_argument("--admin-url", default=DEFAULT_ADMIN_URL)
    args = parser.parse_args(argv)
    table = []
    for db in args.databases:
        for n in args.items:
            if db == "sqlite":
                with tempfile.TemporaryDirectory(prefix="ms-bench-") as tmp:
                    row = _measure(f"sqlite:///{tmp}/b.db", n, args.share, args.repeats)
            else:
                from tests.dbfixtures import create_postgres_database, drop_postgres_database

                url = create_postgres_database(args.admin_url)
                try:
                    row = _measure(url, n, args.share, args.repeats)
                finally:
                    drop_postgres_database(args.admin_url, url)
            table.append([db, *row])
            print(f"  {db} {n} items done", flush=True)
    print_table(
        ["database", "items", "labels", "choose item", "progress", "next_item (all)",
         "count labels (saved)"],
        table,
        title="next item for an expert who has labelled nothing (medians)",
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
