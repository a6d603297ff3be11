"""Active vs random labelling through the service's own functions: learning curves on Bandai.

Per seed ``s`` (``--seeds``) a fresh SQLite database (a temporary file, migrated) is built
with the service's use cases only:

1. the walk / bow / bye x 12 style takes of the Bandai Namco corpus (``_001`` clips, read
   in place from ``--data``) stored with :func:`app.services.takes.create_take`, one
   fragment each (its first 120 frames, action = the content) with
   :func:`app.services.fragments.create_fragment`, content matching (``matching.run``, 3
   clusters) and three expert users (:func:`app.services.users.create_user`); the project
   hands each item to one expert (``labels_per_item`` 1) and shows no hidden repeats
   (``repeat_share`` 0). This part is built once and copied for every seed;
2. ``--pool`` blends by the service's blend generation (``blends.generate``, strategy
   random, seed ``s``), run by the in-process worker path (:func:`worker.loop.drain`).
   The machine estimates blend generation stores are deleted, so that the models learn
   from the experts' labels only (the service trains on an item's estimate when no
   expert rated it, which would make every blend a training row from the start);
3. each of the three experts rates every seed fragment once through
   :func:`app.services.labels.submit_label` (the fragments' Effort is an input of the
   model, as in ``bench_active_curve``; these 108 ratings are not counted as labels).

Each expert rates with their own seeded rater (``simulated``:
:class:`app.style.simulated.SimulatedAnnotator`, ``nonlinear``:
:class:`app.style.simulated_nonlinear.NonlinearRater`; noise std ``--noise``, optionally
a per-expert bias of +-``--bias``). Then the loop: the experts take turns; one asks the
hand-out function :func:`app.services.handout.next_item`, rates the clip it names and
submits the rating with ``submit_label``. After the first ``--start`` labels and then
every ``--step`` labels a model is trained with ``enqueue_training(kind="krr")`` and the
worker path (the
``models.train`` task: calibrated labels via ``combine_labels``, 10-fold tuning, the
artefact) with ``activate_only_if_not_worse`` off, so every new model becomes active and
the task stores its information scores in ``label_queue`` (``refresh_scores``, the
variance-reduction score of :func:`app.style.active.information_scores`), which orders
the next hand-outs. *Random* is the same loop with every score set back to 0 after each
training, so the hand-out order is the coverage rule and the spread ring only (a fixed
hash order of the blends).

**A label** is one expert rating of a blend handed out by ``next_item``. With one expert
per item and no repeats, every label is a distinct blend and one training row.

**Test MSE**: the active model's artefact predicts ``--test`` held-out blends that are
not in the database (pairs from the service's content-matched candidates, alphas uniform
in [-0.25, 1.25], planned by :func:`app.style.blend_plan.plan_blends` with another seed
and computed with the same :func:`app.motion.interpolation.blend_motions`; their z from
the artefact's own seed coefficients and Efforts). The targets are the noisy ratings of a
fourth, unbiased rater of the same kind; the noise floor beside them is the mean squared
rating noise on the test set (what a perfect model would still score). The experts never
see the test blends.

The table gives, per rater and number of labels, the mean test MSE (of the three factors,
over seeds) of each strategy, the mean paired difference active - random with the share of
seeds where active was better, and the two-sided Wilcoxon signed-rank p-value over the
seeds; then how many labels active choice needs to reach random choice's mean MSE at the
largest budget (linear interpolation on the mean curve; issue 13 asks for <= 60 against
random's 100). ``--out DIR`` writes curves.json and learning_curves.png (every step).

Run: ``.venv/bin/python -m bench.bench_active_service [--seeds 10] [--quick] [--out DIR]``
(``--criterion`` scores the queue by another of :data:`app.style.active.CRITERIA`).

Measured (2026-12-18, shared 2-core machine, busy: load average 4-6 from other jobs and a
second run of this bench alongside; defaults: 10 seeds, 240 blends generated per seed
(232-237 unflagged), 150 test blends, noise 0.3, no bias, first model at 10 labels, then
every 5; 29.5 min in all, 62-323 s per seed, 69 s for one seed alone). The queue's
criterion is the service's, ``variance_reduction``. Test MSE, mean of the three factors and
of the 10 seeds; d = active - random; p = Wilcoxon over the seeds:

    labels   simulated: active  random  d       p        nonlinear: active  random  d       p
    10                  0.440   0.440   0       -                   1.935   1.935   0       -
    20                  0.216   0.252  -0.037   0.02                1.125   1.472  -0.347   0.04
    30                  0.186   0.260  -0.074   0.002               1.072   1.292  -0.220   0.004
    40                  0.179   0.222  -0.043   0.002               1.041   1.138  -0.097   0.08
    60                  0.172   0.190  -0.018   0.004               0.948   1.129  -0.181   0.03
    80                  0.170   0.189  -0.019   0.23                0.921   1.020  -0.099   0.03
    100                 0.164   0.180  -0.016   0.19                0.917   0.933  -0.015   0.16
    noise floor         0.087                                       0.082

Labels active choice needs to reach random choice's mean MSE at 100 labels: **39**
(simulated) and **72** (non-linear). Issue 13's target (<= 60 with both raters) is **not
met**, and the 39 is not robust: one seed (6) has a random-choice model that ends at 0.300
(the other nine 0.156-0.205); leaving that seed out active choice needs 91 labels (leaving
out any other seed 34-39), and on the median curves 99. Under the non-linear rater 72
(leaving one seed out 59-73, median curves 75).

What it does show: through the service, active choice is clearly ahead from 20 to 60
labels (Wilcoxon p < 0.05 at 20, 30, 40 and 60 labels under the simulated rater, at 20, 30,
60 and 80 under the non-linear one); with 30 labels it is where random choice is with 60
(0.186 against 0.190; non-linear: 40 labels, 1.041 against 1.129). From about 60 labels
on both curves flatten and converge, so the labels needed to match random's *100-label*
figure swing by tens of labels with a few thousandths of MSE. Under the non-linear rater
both stay far above the floor (Flow alone 1.84 / 1.78 at 100 labels): the model's error
there is not one that a choice of blends removes.

A second set of seeds, same day (``--first-seed 10``, seeds 10-19, 20 min under the same
load): 68 (simulated; leaving one seed out 62-72, the median active curve never reaches the
median random one) and 68 (non-linear; 59-69, median curves 69); at 100 labels 0.165 /
0.871 against 0.172 / 0.930 (non-linear p = 0.01). Over all 20 seeds: **54** (simulated;
leaving one seed out 49-73) and **69** (non-linear; 68-71, median curves 74), active
choice ahead at every budget from 20 to 80 labels under both raters (Wilcoxon p < 0.02
except 40 labels non-linear, p = 0.08) and at 100 under the non-linear one (0.894 against
0.931, p = 0.004). So with 20 seeds the simulated rater's figure is under 60, narrowly and
not robustly, and the non-linear rater's is not: the acceptance (both raters) is not met.

The largest posterior variance as the queue's criterion (``--criterion variance``, same
seeds and run conditions): 40 (simulated; 84 without seed 6, median curves 84) and 76
(non-linear; leaving one seed out 69-79, median curves 63); test MSE at 100 labels active
0.165 / 0.971 against random 0.180 / 0.933. Variance reduction is kept as the service's
criterion for its lower non-linear curve from 60 labels on (0.948 / 0.921 / 0.917 at
60 / 80 / 100 against 0.952 / 0.922 / 0.971), not for a significant difference.
``bench_active_curve`` compares all three criteria on the core alone.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.style.active import CRITERIA
from bench.bench_active_curve import RATERS, labels_to_reach, wilcoxon_p, write_outputs
from bench.bench_style import BANDAI, STYLES
from bench.common import print_table

CONTENTS = ("walk", "bow", "bye")
MAX_FRAMES = 120
N_EXPERTS = 3
SECRET = "bench-active-service-secret-0123456789abcdefghijklmnopqrstuvwxyz"


@dataclass
class Database:
    """A migrated SQLite file, its engine, session factory and settings."""

    path: Path
    settings: object
    engine: object
    factory: object

    @classmethod
    def open(cls, path: Path) -> Database:
        from app.db import build_engine, build_session_factory
        from app.settings import Settings

        url = f"sqlite:///{path}"
        settings = Settings(
            database_url=url, environment="test", secret_key=SECRET,
            var_dir=path.parent / "var", in_process_worker=False, seed_demo=False,
            activate_only_if_not_worse=False,
        )  # fmt: skip
        engine = build_engine(url)
        return cls(path, settings, engine, build_session_factory(engine))

    def copy(self, path: Path) -> Database:
        self.engine.dispose()
        for suffix in ("", "-wal", "-shm"):
            src = Path(f"{self.path}{suffix}")
            if src.exists():
                shutil.copyfile(src, f"{path}{suffix}")
        return Database.open(path)

    def drain(self) -> None:
        from worker.loop import drain

        drain(self.factory, self.settings)

    def close(self) -> None:
        self.engine.dispose()


def build_template(data_dir: Path, path: Path) -> tuple[Database, list[int]]:
    """Takes, fragments, matching, experts and the project settings; the expert ids."""
    from app.migrate import migrate
    from app.services.fragments import create_fragment
    from app.services.matching import enqueue_matching
    from app.services.project import update_project_settings
    from app.services.takes import create_take
    from app.services.users import create_user

    migrate(f"sqlite:///{path}")
    db = Database.open(path)
    with db.factory() as session:
        for content in CONTENTS:
            for style in STYLES:
                name = f"dataset-1_{content}_{style}_001.bvh"
                take = create_take(session, (data_dir / name).read_bytes(), filename=name,
                                   performer=style)  # fmt: skip
                create_fragment(session, take.id, action=content, start=0,
                                end=min(take.n_frames, MAX_FRAMES))  # fmt: skip
        experts = [
            create_user(session, f"expert-{e + 1}", "expert", secret=SECRET, with_token=False)[0].id
            for e in range(N_EXPERTS)
        ]
        update_project_settings(session, {"labels_per_item": 1, "repeat_share": 0.0})
        session.commit()
        enqueue_matching(session, n_clusters=len(CONTENTS))
    db.drain()
    return db, experts


def generate_pool(db: Database, count: int, seed: int) -> list[int]:
    """``count`` blends by the service's generation (strategy random); their machine
    estimates are deleted (see the module notes). Returns the unflagged blend ids."""
    import sqlalchemy as sa

    from app.services.blends import enqueue_blend_generation
    from app.tables import Blend, Label

    with db.factory() as session:
        enqueue_blend_generation(session, count=count, seed=seed, strategy="random")
    db.drain()
    with db.factory() as session:
        session.execute(sa.delete(Label).where(Label.source == "estimate",
                                               Label.blend_id.is_not(None)))  # fmt: skip
        session.commit()
        return list(session.scalars(
            sa.select(Blend.id).where(Blend.flagged.is_(False)).order_by(Blend.id)))


def held_out_blends(db: Database, count: int, seed: int, exclude: set):
    """Test blends outside the database: ``(pairs of fragment ids (n, 2), alpha, motions)``."""
    from app.motion.interpolation import blend_motions
    from app.services.blends import candidate_pairs, pair_lengths
    from app.services.motion_views import load_item_motion
    from app.style.blend_plan import plan_blends

    with db.factory() as session:
        pairs = candidate_pairs(session)
        plan = plan_blends(pairs, count + len(exclude), -0.25, 1.25, seed=seed,
                           lengths=pair_lengths(session, pairs)).items()  # fmt: skip
        plan = [p for p in plan if (p[0], p[1], round(p[2], 3)) not in exclude][:count]
        motions = {f: load_item_motion(session, "fragment", f) for p in plan for f in p[:2]}
    out = [blend_motions(motions[i], motions[j], a) for i, j, a in plan]
    return np.array([p[:2] for p in plan], dtype=np.int64), np.array([p[2] for p in plan]), out


def describe_items(db: Database, fragment_ids, blend_ids, test_motions) -> dict:
    """Per rater: descriptors of the fragments, the pool blends and the test blends."""
    from app.services.motion_views import load_item_motion

    with db.factory() as session:
        frag = [load_item_motion(session, "fragment", f) for f in fragment_ids]
        pool = [load_item_motion(session, "blend", b) for b in blend_ids]
    return {
        name: {
            "fragment": dict(zip(fragment_ids, (fn(m) for m in frag), strict=True)),
            "blend": dict(zip(blend_ids, (fn(m) for m in pool), strict=True)),
            "test": np.array([fn(m) for m in test_motions]),
        }
        for name, (_, fn, _) in RATERS.items()
    }


def experts_of(name: str, seed: int, noise: float, bias: float) -> list:
    """The three experts' raters (own noise seeds; bias +bias, 0, -bias on every factor)."""
    cls = RATERS[name][0]
    offsets = np.linspace(bias, -bias, N_EXPERTS)
    return [
        cls(seed=1000 * seed + e, noise_std=noise, bias=(float(b),) * 3)
        for e, b in enumerate(offsets)
    ]


def rate_fragments(db: Database, experts: list[int], raters: list, desc: dict) -> None:
    """Every expert rates every seed fragment once (not counted as labels)."""
    from app.services.labels import submit_label
    from app.tables import User

    with db.factory() as session:
        for uid, rater in zip(experts, raters, strict=True):
            user = session.get(User, uid)
            for fid, d in desc.items():
                submit_label(session, user, "fragment", fid, _values(rater, f"f:{fid}", d))


def _values(rater, key: str, d) -> dict[str, float]:
    e = rater.rate_descriptors(key, d)
    return {"flow": float(e[0]), "weight": float(e[1]), "time": float(e[2])}


def train(db: Database) -> int:
    """One training job through the worker path; returns the active model's id."""
    from app.services.trained_models import active_model
    from app.services.training import enqueue_training

    with db.factory() as session:
        enqueue_training(session, kind="krr")
    db.drain()
    with db.factory() as session:
        return int(active_model(session).id)


def test_mse(db: Database, test_pairs, test_alpha, E_test) -> np.ndarray:
    """Per-factor test MSE (3,) of the active model's artefact on the held-out blends."""
    from app.services.trained_models import active_model, load_model_artifact
    from app.style.features import build_z

    with db.factory() as session:
        artifact = load_model_artifact(active_model(session))
    index = {int(f): k for k, f in enumerate(artifact.fragment_ids)}
    rows = np.array([[index[int(i)], index[int(j)]] for i, j in test_pairs], dtype=np.int64)
    Z = build_z(artifact.fragment_coefficients, artifact.fragment_efforts, rows, test_alpha)
    return ((artifact.model.predict(Z) - E_test) ** 2).mean(0)


def labelling_loop(db: Database, experts: list[int], raters: list, desc: dict, *,
                   strategy: str, budgets: list[int], step: int, test) -> dict:
    """Experts take turns: next item, rating, submission; train every ``step`` labels.

    Returns ``{"n_labels": [...], "mse_per_factor": [...], "models": n, "scored": [...]}``.
    """
    import sqlalchemy as sa

    from app.services.handout import next_item
    from app.services.labels import submit_label
    from app.tables import User
    from app.tables.labels import LabelQueueItem

    out = {"n_labels": [], "mse_per_factor": [], "models": 0, "scored": []}
    n = 0
    with db.factory() as session:
        users = [session.get(User, uid) for uid in experts]
        while n < budgets[-1]:
            turn = n % len(users)
            item = next_item(session, users[turn])
            if item is None:
                raise RuntimeError(f"the queue ran dry after {n} labels")
            if item.item_type != "blend":
                raise RuntimeError(f"expected a blend, got {item.item_type} {item.item_id}")
            key = f"b:{item.item_id}"
            submit_label(session, users[turn], "blend", item.item_id,
                         _values(raters[turn], key, desc[item.item_id]))  # fmt: skip
            n += 1
            if n >= budgets[0] and (n - budgets[0]) % step == 0:
                session.close()
                train(db)
                out["models"] += 1
                with db.factory() as s2:
                    scored = s2.scalar(sa.select(sa.func.count()).select_from(LabelQueueItem)
                                       .where(LabelQueueItem.score > 0))  # fmt: skip
                    out["scored"].append(int(scored or 0))
                    if strategy == "random":
                        s2.execute(sa.update(LabelQueueItem).values(score=0.0))
                        s2.commit()
                out["n_labels"].append(n)
                out["mse_per_factor"].append(test_mse(db, *test).tolist())
    return out


def run(args) -> dict:
    """Every curve: ``{rater: {"active": (S, B), "random": (S, B), "floor": (S,), ...}}``."""
    import sqlalchemy as sa

    from app.tables import Blend, Fragment

    budgets = list(range(args.start, args.max_labels + 1, args.step))
    tmp = Path(tempfile.mkdtemp(prefix="bench_active_service_"))
    t0 = time.perf_counter()
    try:
        template, experts = build_template(args.data, tmp / "template.db")
        print(f"template database (36 takes, fragments, matching, {N_EXPERTS} experts) in "
              f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
        res = {name: {"active": [], "random": [], "floor": [], "active_per_factor": [],
                      "random_per_factor": [], "models": [], "scored": []}
               for name in RATERS}  # fmt: skip
        for s in range(args.first_seed, args.first_seed + args.seeds):
            t1 = time.perf_counter()
            base = template.copy(tmp / f"seed{s}.db")
            blend_ids = generate_pool(base, args.pool, seed=s)
            with base.factory() as session:
                frag_ids = list(session.scalars(sa.select(Fragment.id).order_by(Fragment.id)))
                exclude = {(b.fragment_i_id, b.fragment_j_id, round(b.alpha, 3))
                           for b in session.scalars(sa.select(Blend))}  # fmt: skip
            pairs, alpha, motions = held_out_blends(base, args.test, 10_000 + s, exclude)
            desc = describe_items(base, frag_ids, blend_ids, motions)
            for name in RATERS:
                raters = experts_of(name, s, args.noise, args.bias)
                rated = base.copy(tmp / f"seed{s}_{name}.db")
                rate_fragments(rated, experts, raters, desc[name]["fragment"])
                judge = RATERS[name][0](seed=1000 * s + 99, noise_std=args.noise)
                E_test = np.array([judge.rate_descriptors(f"test{k}", d)
                                   for k, d in enumerate(desc[name]["test"])])  # fmt: skip
                clean = RATERS[name][2](desc[name]["test"])
                res[name]["floor"].append(float(((E_test - clean) ** 2).mean()))
                for strategy in ("active", "random"):
                    db = rated.copy(tmp / f"seed{s}_{name}_{strategy}.db")
                    c = labelling_loop(db, experts, raters, desc[name]["blend"],
                                       strategy=strategy, budgets=budgets, step=args.step,
                                       test=(pairs, alpha, E_test))  # fmt: skip
                    db.close()
                    M = np.array(c["mse_per_factor"])
                    res[name][strategy].append(M.mean(1))
                    res[name][f"{strategy}_per_factor"].append(M)
                    res[name]["models"].append(c["models"])
                    res[name]["scored"].append(c["scored"])
                rated.close()
            base.close()
            for f in tmp.glob(f"seed{s}*"):
                f.unlink()
            last = {n: f"{np.mean(res[n]['active'][-1][-1]):.3f}/"
                       f"{np.mean(res[n]['random'][-1][-1]):.3f}" for n in RATERS}  # fmt: skip
            print(f"seed {s}: {len(blend_ids)} pool blends, {len(pairs)} test blends, "
                  f"MSE at {budgets[-1]} labels active/random "
                  + ", ".join(f"{n} {v}" for n, v in last.items())
                  + f" ({time.perf_counter() - t1:.0f} s)", flush=True)
        template.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        name: {
            "budgets": budgets,
            "active": np.array(r["active"]),
            "random": np.array(r["random"]),
            "floor": np.array(r["floor"]),
            "active_per_factor": np.array(r["active_per_factor"]),
            "random_per_factor": np.array(r["random_per_factor"]),
            "models_trained": r["models"],
            "scored_items": r["scored"],
        }
        for name, r in res.items()
    }


def _labels(v: float | None) -> str:
    return "never" if v is None else f"{v:.0f}"


def report(results: dict, seeds: int, shown: list[int]) -> dict:
    """Print the tables; returns ``{rater: labels active choice needs (or None)}``."""
    needed = {}
    for name, r in results.items():
        A, R, n = r["active"], r["random"], r["budgets"]
        rows = []
        for b in shown:
            k = n.index(b)
            d = A[:, k] - R[:, k]
            p = wilcoxon_p(d)
            rows.append([
                b, f"{A[:, k].mean():.3f}", f"{R[:, k].mean():.3f}", f"{d.mean():+.3f}",
                f"{(d < 0).sum()}/{len(d)}",
                ("same start" if np.allclose(d, 0) else "n/a") if p is None else f"{p:.3g}",
                f"{r['floor'].mean():.3f}",
            ])  # fmt: skip
        print_table(
            ["labels", "active MSE", "random MSE", "active - random", "active better",
             "Wilcoxon p", "noise floor"],
            rows,
            title=f"rater {name} through the service: test MSE of the active model (mean of "
            f"3 factors, mean over {seeds} seeds)",
        )  # fmt: skip
        target = R[:, -1].mean()
        need = labels_to_reach(n, A.mean(0), target)
        needed[name] = need
        per_seed = [labels_to_reach(n, a, t) for a, t in zip(A, R[:, -1], strict=True)]
        median = labels_to_reach(n, np.median(A, 0), float(np.median(R[:, -1])))
        loo = [
            labels_to_reach(n, np.delete(A, k, 0).mean(0), np.delete(R[:, -1], k).mean())
            for k in range(len(A))
        ] if len(A) > 2 else []
        print(
            f"  random choice reaches {target:.3f} with {n[-1]} labels; active choice reaches "
            + ("it within the budgets: never" if need is None else f"it with {need:.0f} labels")
            + f" (target <= 60: {'met' if need is not None and need <= 60 else 'not met'})"
            + "\n  per seed, labels active choice needs for that seed's random MSE: "
            + ", ".join("-" if v is None else f"{v:.0f}" for v in per_seed)
            + "\n  on the median curves: " + _labels(median)
            + ("; leaving one seed out: " + ", ".join(_labels(v) for v in loo) if loo else "")
            + "\n  per factor at the largest budget (flow / weight / time): active "
            + " / ".join(f"{v:.3f}" for v in r["active_per_factor"][:, -1].mean(0))
            + ", random "
            + " / ".join(f"{v:.3f}" for v in r["random_per_factor"][:, -1].mean(0))
        )
        print()
    return needed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="bench.bench_active_service", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--data", type=Path, default=BANDAI)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds first-seed, ...")
    parser.add_argument("--pool", type=int, default=240, help="blends generated per seed")
    parser.add_argument("--test", type=int, default=150, help="held-out test blends per seed")
    parser.add_argument("--start", type=int, default=10, help="labels before the first model")
    parser.add_argument("--step", type=int, default=5, help="labels between trainings")
    parser.add_argument("--max-labels", type=int, default=100)
    parser.add_argument("--noise", type=float, default=0.3)
    parser.add_argument("--bias", type=float, default=0.0,
                        help="expert biases +bias, 0, -bias (every factor)")  # fmt: skip
    parser.add_argument("--criterion", choices=CRITERIA, default=None,
                        help="the queue's information criterion (default: the service's, "
                        "label_queue.SCORE_CRITERION)")
    parser.add_argument("--quick", action="store_true",
                        help="1 seed, 40 pool blends, 30 test blends, labels 6..16 step 5")
    parser.add_argument("--out", type=Path, default=None, help="write curves.json and a PNG")
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.pool, args.test = 1, 40, 30
        args.start, args.step, args.max_labels = 6, 5, 16
    if not args.data.is_dir():
        print(f"bench_active_service: corpus not found at {args.data}", file=sys.stderr)
        return 2
    if args.start < 6 or (args.max_labels - args.start) % args.step:
        parser.error("need --start >= 6 and --max-labels = --start + a multiple of --step")
    if args.pool < args.max_labels + 5:
        parser.error("need --pool > --max-labels (some blends may be flagged)")
    from app.services import label_queue

    if args.criterion is not None:
        label_queue.SCORE_CRITERION = args.criterion
    print(f"information criterion of the queue scores: {label_queue.SCORE_CRITERION}")
    t0 = time.perf_counter()
    results = run(args)
    print()
    budgets = results[next(iter(results))]["budgets"]
    shown = sorted({b for b in (10, 20, 30, 40, 60, 80, 100) if b in budgets}
                   | {budgets[0], budgets[-1]})  # fmt: skip
    report(results, args.seeds, shown)
    if args.out:
        write_outputs(results, args.out)
        print(f"curves and plot written to {args.out}")
    print(f"total {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
