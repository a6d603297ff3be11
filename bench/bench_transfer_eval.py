"""Measurements behind `bench.bench_transfer`: does a transfer move the simulated rating
towards the style asked for, and how far can the figures be trusted?

Every distance is Euclidean, in Effort units, between a rating of the simulated annotator
(`app.style.simulated`; noise-free unless said) and a target. A target is *reachable* when
it is the noise-free rating of an actual blend of two content-neighbours of one content at
alpha0 in [0.1, 0.9] (`reachable_target`): the database can meet it exactly, so what is
left is the model's error and the synthesis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.motion import bvh
from app.motion import pose as pose_mod
from app.motion.charts import from_chart
from app.motion.rotations import axis_angle_matrix, expmap_to_matrix, matrix_to_expmap
from app.motion.skeleton import Motion
from app.style.inversion import invert_style
from app.style.simulated import SimulatedAnnotator
from app.style.transfer.database import TransferDatabase
from app.style.transfer.pieces import blend_piece
from app.style.transfer.pipeline import transfer_style
from app.style.vocabulary import ALPHA_RANGE

CLEAN = SimulatedAnnotator(seed=0, noise_std=0.0)
NOISY = SimulatedAnnotator(seed=0)  # the default rating noise, 0.3 per factor
K = 5
HELD_OUT_STYLES = ("musical", "giant", "chimpira")  # no fragment of the database has them
DB_STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)  # fmt: skip


def rate(motion: Motion, annotator: SimulatedAnnotator = CLEAN, item: str = "item"):
    return annotator.rate_motion(item, motion)


def dist(a, b) -> float:
    return float(np.linalg.norm(np.subtract(a, b)))


def blend_motion(db: TransferDatabase, a: int, b: int, alpha: float) -> Motion:
    """The blend of fragments ``a`` and ``b`` at ``alpha`` alone (no joins, no feet)."""
    P = blend_piece(db, a, b, alpha)
    return pose_mod.decode(from_chart(P, db.charts), db.motions[a])


def same_content(db: TransferDatabase, i: int, k: int = K) -> np.ndarray:
    """The content-neighbours of ``i`` (``i`` first) that share its content."""
    return np.array([n for n in db.neighbours(i, k) if db.contents[n] == db.contents[i]])


def at_end(alpha: float, lo: float = ALPHA_RANGE[0], hi: float = ALPHA_RANGE[1]) -> bool:
    return min(abs(alpha - lo), abs(alpha - hi)) < 1e-3


def z_rows(db: TransferDatabase, a, b, alpha) -> np.ndarray:
    a, b = np.atleast_1d(a), np.atleast_1d(b)
    al = np.broadcast_to(np.atleast_1d(np.asarray(alpha, float)), a.shape)
    C, E = db.coefficients, db.effort
    return np.hstack([C[a], C[b], E[a], E[b], al[:, None]])


def same_content_pairs(db: TransferDatabase, n: int, seed: int) -> list[tuple[int, int]]:
    """``n`` distinct ordered pairs of content-neighbours of one content (seeded)."""
    rng = np.random.default_rng(seed)
    pairs: list[tuple[int, int]] = []
    while len(pairs) < n:
        i = int(rng.integers(db.n_fragments))
        j = int(rng.choice(same_content(db, i)[1:]))
        if (i, j) not in pairs:
            pairs.append((i, j))
    return pairs


# -- the rater and the model --------------------------------------------------------------


def moved(motion: Motion, degrees: float, shift) -> Motion:
    """The whole take turned ``degrees`` about the vertical and shifted (root channels)."""
    R = axis_angle_matrix(1, np.deg2rad(degrees))
    rot, tra = motion.rotations.copy(), motion.translations.copy()
    rot[:, 0] = matrix_to_expmap(R @ expmap_to_matrix(rot[:, 0]))
    tra[:, 0] = tra[:, 0] @ R.T + np.asarray(shift, dtype=np.float64)
    return dataclasses.replace(motion, rotations=rot, translations=tra)


@dataclass
class RaterChecks:
    move_change: float  # largest change of any factor, any fragment, moved 20 m
    turn_change: float  # ... turned 90 degrees about the vertical
    r2: tuple  # per factor: seed ratings interpolated linearly in alpha vs blend ratings
    r2_all: float
    noise_floor: float  # mean distance of a noisy rating (std 0.3) from the noise-free one
    noise_floor_p90: float


def rater_checks(db: TransferDatabase, n_pairs: int = 25, seed: int = 0) -> RaterChecks:
    moves, turns = [], []
    for m in db.motions:
        r = rate(m)
        moves.append(np.abs(rate(moved(m, 0.0, (2000.0, 0.0, 0.0))) - r).max())
        turns.append(np.abs(rate(moved(m, 90.0, (0.0, 0.0, 0.0))) - r).max())
    lin, got = [], []
    for a, b in same_content_pairs(db, n_pairs, seed):
        ra, rb = rate(db.motions[a]), rate(db.motions[b])
        for al in np.linspace(*ALPHA_RANGE, 7):
            lin.append((1 - al) * ra + al * rb)
            got.append(rate(blend_motion(db, a, b, al)))
    lin, got = np.array(lin), np.array(got)
    res = ((got - lin) ** 2).sum(axis=0)
    tot = ((got - got.mean(axis=0)) ** 2).sum(axis=0)
    noise = [dist(rate(m, NOISY, f"floor{n}"), rate(m)) for n, m in enumerate(db.motions * 5)]
    return RaterChecks(
        float(max(moves)), float(max(turns)), tuple((1 - res / tot).round(3).tolist()),
        float(1 - res.sum() / tot.sum()), float(np.mean(noise)), float(np.percentile(noise, 90)),
    )  # fmt: skip


def model_error_by_alpha(db, model, alphas, n_pairs: int = 25, seed: int = 1) -> dict:
    """Mean distance of the model's prediction from the noise-free rating of the blend, per
    alpha, over ``n_pairs`` same-content pairs."""
    pairs = same_content_pairs(db, n_pairs, seed)
    out = {}
    for al in alphas:
        a, b = np.array(pairs).T
        pred = model.predict(z_rows(db, a, b, al))
        out[float(al)] = float(np.mean(
            [dist(p, rate(blend_motion(db, i, j, al)))
             for p, (i, j) in zip(pred, pairs, strict=True)]
        ))  # fmt: skip
    return out


# -- (a) inversion on reachable targets -----------------------------------------------------


def reachable_target(db: TransferDatabase, i: int, rng) -> tuple[np.ndarray, tuple]:
    """Noise-free rating of a blend of two same-content neighbours of ``i`` at alpha0 in
    [0.1, 0.9], and ``(a, b, alpha0)``."""
    cand = same_content(db, i)
    a, b = (int(x) for x in rng.choice(cand, 2, replace=False))
    al = float(rng.uniform(0.1, 0.9))
    return rate(blend_motion(db, a, b, al)), (a, b, al)


@dataclass
class Inversions:
    distances: np.ndarray  # noise-free rating of the chosen blend to the target
    noisy: np.ndarray  # the same rated with the default noise
    predicted: np.ndarray  # the model's predicted distance (eq. 12 objective)
    alphas: np.ndarray

    def summary(self) -> dict:
        d = self.distances
        return {
            "n": len(d),
            "within_0.5": float(np.mean(d <= 0.5)),
            "median": float(np.median(d)),
            "mean": float(np.mean(d)),
            "p90": float(np.percentile(d, 90)),
            "median_noisy": float(np.median(self.noisy)),
            "median_predicted": float(np.median(self.predicted)),
            "alpha_at_end": float(np.mean([at_end(a) for a in self.alphas])),
            "alpha_outside_01": float(np.mean((self.alphas < 0) | (self.alphas > 1))),
        }


def inversions(db, model, n: int = 60, seed: int = 0, **inv) -> Inversions:
    """(a): ``n`` reachable targets, one per fragment (seeded order), eq. 12 over that
    fragment's K candidates, the chosen blend synthesized and rated."""
    rng = np.random.default_rng(seed)
    order = np.resize(rng.permutation(db.n_fragments), n)
    d, dn, dp, al = [], [], [], []
    for t, i in enumerate(order):
        target, _ = reachable_target(db, int(i), rng)
        neigh = db.neighbours(int(i), K)
        res = invert_style(model, target, db.coefficients[neigh], db.effort[neigh], **inv)
        out = blend_motion(db, int(neigh[res.k]), int(neigh[res.l]), res.alpha)
        d.append(dist(rate(out), target))
        dn.append(dist(rate(out, NOISY, f"inv{seed}_{t}"), target))
        dp.append(res.distance)
        al.append(res.alpha)
    return Inversions(np.array(d), np.array(dn), np.array(dp), np.array(al))


# -- slices of a transfer ------------------------------------------------------------------


@dataclass
class Slices:
    """Per snippet of one transfer: input and output ratings, the target, the rating of the
    standalone blend (same pair and alpha, no joins, no feet)."""

    lengths: np.ndarray
    contents: list
    targets: np.ndarray
    r_in: np.ndarray
    r_out: np.ndarray
    r_alone: np.ndarray
    r_out_noisy: np.ndarray
    alphas: np.ndarray
    unreachable: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    reach_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def d_in(self):
        return np.linalg.norm(self.r_in - self.targets, axis=1)

    def d_out(self):
        return np.linalg.norm(self.r_out - self.targets, axis=1)

    def d_alone(self):
        return np.linalg.norm(self.r_alone - self.targets, axis=1)

    def join_drift(self):
        return np.linalg.norm(self.r_out - self.r_alone, axis=1)

    def weighted(self, d) -> float:
        return float(np.average(d, weights=self.lengths))


def slices(db, Y: Motion, result, tag: str = "s") -> Slices:
    rep = result.report
    idx = {f: n for n, f in enumerate(db.ids)}
    rows = []
    for n, s in enumerate(rep.snippets):
        a, b = (idx[p] for p in s.pair)
        out = result.motion.slice(s.output_start, s.output_end)
        rows.append((
            s.input_end - s.input_start, db.contents[idx[s.fragment]], s.requested_target,
            rate(Y.slice(s.input_start, s.input_end)), rate(out),
            rate(blend_motion(db, a, b, s.alpha)), rate(out, NOISY, f"{tag}{n}"), s.alpha,
            s.unreachable, s.target_distance,
        ))  # fmt: skip
    cols = list(zip(*rows, strict=True))
    return Slices(
        np.array(cols[0], float), list(cols[1]), np.array(cols[2]), np.array(cols[3]),
        np.array(cols[4]), np.array(cols[5]), np.array(cols[6]), np.array(cols[7]),
        np.array(cols[8], bool), np.array(cols[9], float),
    )  # fmt: skip


# -- (b) per-snippet reachable targets on the long input -----------------------------------


def per_snippet_targets(db, Y: Motion, model, seed: int = 0) -> np.ndarray:
    """Segment once; per snippet a reachable target from its matched fragment's
    neighbours; returned as an (F_in, 3) trajectory, constant over each snippet."""
    seg = transfer_style(Y, db, model, (0.0, 0.0, 0.0), clean_feet=False).report
    idx = {f: n for n, f in enumerate(db.ids)}
    rng = np.random.default_rng(seed)
    traj = np.zeros((Y.n_frames, 3))
    for s in seg.snippets:
        traj[s.input_start : s.input_end], _ = reachable_target(db, idx[s.fragment], rng)
    return traj


# -- (c) whole takes of held-out performers ------------------------------------------------


@dataclass
class TakeCase:
    content: str
    source: str  # held-out style of the input take
    style: str  # database style whose take's rating is the target
    d_in: float
    d_out: float
    d_out_noisy: float
    drift: float  # frame-weighted distance of the output slices from their standalone blends


def take(data_dir: Path, content: str, style: str) -> Motion:
    return bvh.parse((data_dir / f"dataset-1_{content}_{style}_001.bvh").read_text())


def whole_takes(
    db,
    model,
    data_dir: Path,
    contents=("walk", "bow", "bye"),
    sources=HELD_OUT_STYLES,
    styles=DB_STYLES,
    target_frames: int | None = None,
    **options,
) -> list[TakeCase]:
    """(c): every (held-out input style, database target style) pair per content; the
    target is the rating of the whole take in that style, or of its first
    ``target_frames`` (the database fragment itself when 120)."""
    cases = []
    for content in contents:
        targets = {s: rate(take(data_dir, content, s).slice(0, target_frames)) for s in styles}
        for src in sources:
            Y = take(data_dir, content, src)
            r_in = rate(Y)
            for st in styles:
                res = transfer_style(Y, db, model, targets[st], **options)
                sl = slices(db, Y, res, f"c{content}{src}{st}")
                cases.append(TakeCase(
                    content, src, st, dist(r_in, targets[st]),
                    dist(rate(res.motion), targets[st]),
                    dist(rate(res.motion, NOISY, f"c_{content}_{src}_{st}"), targets[st]),
                    sl.weighted(sl.join_drift()),
                ))  # fmt: skip
    return cases


def whole_take_summary(cases: list[TakeCase]) -> dict:
    d_in = np.array([c.d_in for c in cases])
    d_out = np.array([c.d_out for c in cases])
    noisy = np.array([c.d_out_noisy for c in cases])
    return {
        "n": len(cases),
        "closer": float(np.mean(d_out < d_in)),
        "mean_in": float(d_in.mean()),
        "mean_out": float(d_out.mean()),
        "ratio": float(d_out.mean() / d_in.mean()),
        "mean_out_noisy": float(noisy.mean()),
        "drift": float(np.mean([c.drift for c in cases])),
        "by_content": {
            c: (float(np.mean([x.d_in for x in cases if x.content == c])),
                float(np.mean([x.d_out for x in cases if x.content == c])),
                float(np.mean([x.d_out < x.d_in for x in cases if x.content == c])))
            for c in dict.fromkeys(x.content for x in cases)
        },
    }  # fmt: skip
