"""Style transfer (sec. 7) on real Bandai clips, with the simulated annotator as the expert.

The database is bow/bye/guide clips in 11 styles, labelled by a noise-free simulated
annotator; a kernel ridge model is trained on blends of content-neighbours rated by the
same annotator. The input concatenates the three clips in the held-out 12th style.
"""

from __future__ import annotations

import dataclasses
import json

import joblib
import numpy as np
import pytest

from app.motion import bvh, pose
from app.motion.errors import ShapeError, SkeletonMismatch
from app.motion.interpolation import blend_motions
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Skeleton
from app.style.features import build_z, fit_content_basis
from app.style.models import make_model
from app.style.simulated import SimulatedAnnotator
from app.style.transfer.database import TransferDatabase, build_database
from app.style.transfer.feet import map_contacts
from app.style.transfer.pipeline import transfer_style
from app.style.transfer.targets import interpolate_keyframes

pytestmark = [pytest.mark.realdata, pytest.mark.slow]

STYLES = (
    "normal", "happy", "sad", "angry", "proud", "not-confident",
    "masculinity", "feminine", "childish", "old", "tired", "active",
)  # fmt: skip
CONTENTS = ("bow", "bye", "guide")
HELD_OUT = "active"
TARGET = np.array([2.0, -1.0, -1.5])
ANNOTATOR = SimulatedAnnotator(seed=0, noise_std=0.0)


def load(bandai_dir, content, style):
    return bvh.parse((bandai_dir / f"dataset-1_{content}_{style}_001.bvh").read_text())


@pytest.fixture(scope="module")
def setup(bandai_dir):
    keys = [(c, s) for s in STYLES if s != HELD_OUT for c in CONTENTS]
    motions = [load(bandai_dir, c, s) for c, s in keys]
    ids = [f"{c}_{s}" for c, s in keys]
    E = np.array([ANNOTATOR.rate_motion(i, m) for i, m in zip(ids, motions, strict=True)])
    feats = [pose.content_features(pose.encode(m)) for m in motions]
    basis = fit_content_basis(feats, 3)
    C = basis.transform(feats)
    db = build_database(motions, E, C, ids=ids)
    rng = np.random.default_rng(0)
    pairs, alphas, Eb = [], [], []
    for n in range(150):
        i = int(rng.integers(len(motions)))
        j = int(rng.choice(db.neighbours(i, 5)[1:]))
        a = float(rng.choice(np.linspace(-0.25, 1.25, 7)))
        pairs.append((i, j))
        alphas.append(a)
        Eb.append(ANNOTATOR.rate_motion(f"b{n}", blend_motions(motions[i], motions[j], a)))
    Z = build_z(C, E, np.array(pairs), np.array(alphas))
    model = make_model("krr", cv=5, random_state=0).fit(Z, np.array(Eb))
    pieces = [load(bandai_dir, c, HELD_OUT) for c in CONTENTS]
    P = np.concatenate([pose.encode(m) for m in pieces])
    Y = pose.decode(P, pieces[0])
    bounds = np.cumsum([0] + [m.n_frames for m in pieces])
    return {"db": db, "model": model, "Y": Y, "bounds": bounds, "basis": basis, "E": E}


@pytest.fixture(scope="module")
def result(setup):
    return transfer_style(setup["Y"], setup["db"], setup["model"], TARGET)


def test_report_covers_the_input_in_order(setup, result):
    Y, rep = setup["Y"], result.report
    assert rep.snippets[0].input_start == 0
    assert rep.snippets[-1].input_end == Y.n_frames
    for a, b in zip(rep.snippets, rep.snippets[1:], strict=False):
        assert a.input_end == b.input_start
        assert a.output_end == b.output_start
    assert rep.snippets[-1].output_end == rep.output_frames == result.motion.n_frames
    assert [s.fragment.split("_")[0] for s in rep.snippets] == list(CONTENTS)
    assert [s.input_start for s in rep.snippets] == list(setup["bounds"][:-1])
    db = setup["db"]
    for s in rep.snippets:
        assert s.pair[0] != s.pair[1]
        assert s.fragment.split("_")[0] == s.pair[0].split("_")[0] == s.pair[1].split("_")[0]
        assert -0.25 <= s.alpha <= 1.25
        assert s.target == tuple(TARGET)
        assert s.distance == pytest.approx(np.linalg.norm(np.subtract(s.predicted, TARGET)))
        assert not s.far
        assert s.content_ssd > 0
    assert result.motion.skeleton.signature() == Y.skeleton.signature()
    assert result.motion.frame_time == Y.frame_time
    d = rep.to_dict()
    json.dumps(d)
    assert set(d["snippets"][0]) >= {
        "input_start",
        "input_end",
        "fragment",
        "pair",
        "alpha",
        "predicted",
        "target",
    }
    assert set(d["snippets"][0]["predicted"]) == {"flow", "weight", "time"}
    assert set(rep.timings_s) >= {"segmentation", "neighbours", "search", "synthesis", "clean_up"}
    assert isinstance(db, TransferDatabase)


def test_output_effort_closer_to_target_than_input(setup, result):
    rep = result.report
    target_dist_in = np.linalg.norm(ANNOTATOR.rate_motion("in", setup["Y"]) - TARGET)
    target_dist_out = np.linalg.norm(ANNOTATOR.rate_motion("out", result.motion) - TARGET)
    assert target_dist_out < 0.6 * target_dist_in
    # the model's own prediction for the output is closer than the matched fragments' Effort
    db = setup["db"]
    matched = np.array([db.effort[db.ids.index(s.fragment)] for s in rep.snippets])
    lengths = np.array([s.input_end - s.input_start for s in rep.snippets], float)
    input_effort = np.average(matched, axis=0, weights=lengths)
    assert np.linalg.norm(np.subtract(rep.predicted, TARGET)) < np.linalg.norm(
        input_effort - TARGET
    )


def root_steps(motion):
    hips = motion.skeleton.index("Hips")
    return np.linalg.norm(np.diff(forward_kinematics(motion)[:, hips], axis=0), axis=1)


def test_joins_are_continuous(setup, result):
    rep = result.report
    joins = [s.output_start for s in rep.snippets[1:]]
    steps = root_steps(result.motion)
    inside = np.delete(steps, [j - 1 for j in joins])
    for j in joins:
        assert steps[j - 1] < 2.0 * inside.max()  # the root never teleports
    assert rep.join_speed_ratio < 2.0
    # the input itself pops at its clip boundaries; the output does not
    p = forward_kinematics(setup["Y"])
    v_in = np.linalg.norm(np.diff(p, axis=0), axis=-1).max(axis=1)
    p_out = forward_kinematics(result.motion)
    v_out = np.linalg.norm(np.diff(p_out, axis=0), axis=-1).max(axis=1)
    for b in setup["bounds"][1:-1]:
        assert v_in[b - 1] > 3 * v_out.max()
    raw = transfer_style(
        setup["Y"],
        setup["db"],
        setup["model"],
        TARGET,
        join_frames=0,
        max_join_frames=0,
        clean_feet=False,
    )
    assert raw.report.join_speed_ratio > 2 * rep.join_speed_ratio


def test_foot_skating_lower_after_cleanup(result):
    rep = result.report
    assert rep.foot_skating_before > 0
    assert rep.foot_skating_after < 0.5 * rep.foot_skating_before


def test_input_contacts_also_reduce_skating(setup):
    res = transfer_style(setup["Y"], setup["db"], setup["model"], TARGET, contacts="input")
    rep = res.report
    assert rep.foot_skating_before > 0
    assert rep.foot_skating_after < rep.foot_skating_before


def test_map_contacts():
    flags = np.array([[1, 0], [1, 0], [0, 1], [0, 1], [1, 1]], bool)
    out = map_contacts(flags, [(0, 2), (2, 5)], [(0, 4), (4, 6)])
    np.testing.assert_array_equal(
        out.astype(int), [[1, 0], [1, 0], [1, 0], [1, 0], [0, 1], [1, 1]]
    )


def test_input_timing_keeps_the_input_frames(setup):
    res = transfer_style(
        setup["Y"], setup["db"], setup["model"], TARGET, timing="input", clean_feet=False
    )
    assert res.motion.n_frames == setup["Y"].n_frames
    for s in res.report.snippets:
        assert (s.output_start, s.output_end) == (s.input_start, s.input_end)


def test_keyframe_targets(setup):
    Y = setup["Y"]
    end = Y.duration
    kf = [(0.0, (2.0, -2.0, -2.0)), (end, (-2.0, 2.0, 2.0))]
    calls = []
    res = transfer_style(
        Y, setup["db"], setup["model"], keyframes=kf, progress=lambda f, m: calls.append((f, m))
    )
    targets = np.array([s.target for s in res.report.snippets])
    assert np.all(np.diff(targets[:, 0]) < 0) and np.all(np.diff(targets[:, 1]) > 0)
    mids = [(s.input_start + s.input_end) / 2 * Y.frame_time for s in res.report.snippets]
    np.testing.assert_allclose(targets, interpolate_keyframes(kf, mids))
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and len(calls) >= 5


def test_interpolate_keyframes():
    kf = [(1.0, (0, 0, 0)), (3.0, (2, -2, 1))]
    np.testing.assert_allclose(
        interpolate_keyframes(kf, [0.0, 1.0, 2.0, 3.0, 9.0]),
        [[0, 0, 0], [0, 0, 0], [1, -1, 0.5], [2, -2, 1], [2, -2, 1]],
    )
    with pytest.raises(ShapeError, match="empty"):
        interpolate_keyframes([], [0.0])
    with pytest.raises(ShapeError, match="distinct"):
        interpolate_keyframes([(1.0, (0, 0, 0)), (1.0, (1, 1, 1))], [0.0])
    with pytest.raises(ShapeError, match="3 finite"):
        interpolate_keyframes([(1.0, (0, 0))], [0.0])


def test_far_input_is_flagged(setup, caplog):
    """A pose no database fragment resembles (arms and legs twisted by ~100 degrees)."""
    Y = setup["Y"].slice(0, setup["bounds"][1])
    rot = Y.rotations.copy()
    for name in ("UpperArm_L", "UpperArm_R", "UpperLeg_L", "UpperLeg_R", "Spine"):
        rot[:, Y.skeleton.index(name)] += (1.2, -0.9, 0.8)
    odd = dataclasses.replace(Y, rotations=rot)
    with caplog.at_level("WARNING", logger="app.style.transfer"):
        res = transfer_style(odd, setup["db"], setup["model"], TARGET, clean_feet=False)
    assert all(s.far for s in res.report.snippets)
    assert res.report.warnings and "exceeds the matching threshold" in res.report.warnings[0]
    assert "exceeds the matching threshold" in caplog.text
    assert all(s.content_ssd > res.report.match_threshold for s in res.report.snippets)
    assert res.report.to_dict()["snippets"][0]["far"] is True
    # the unmodified clip is not flagged
    plain = transfer_style(Y, setup["db"], setup["model"], TARGET, clean_feet=False)
    assert not any(s.far for s in plain.report.snippets)
    assert not any("matching threshold" in w for w in plain.report.warnings)


def test_reach_is_reported_and_clipping_meets_the_reachable_factors(setup, result):
    rep = result.report
    for s in rep.snippets:
        assert np.all(np.array(s.reachable_min) <= np.array(s.predicted) + 1e-9)
        assert np.all(np.array(s.predicted) <= np.array(s.reachable_max) + 1e-9)
        assert s.target_distance <= s.distance + 1e-9 and s.requested_target == s.target
        assert s.unreachable == (s.target_distance > rep.reach_tolerance)
    assert rep.unreachable_snippets == [n for n, s in enumerate(rep.snippets) if s.unreachable]
    far = (3.0, -3.0, 3.0)
    clipped = transfer_style(setup["Y"], setup["db"], setup["model"], far, clip_to_reach=True,
                             clean_feet=False).report
    assert clipped.unreachable_snippets and "out of reach" in clipped.warnings[-1]
    for s in clipped.snippets:
        assert s.requested_target == far
        np.testing.assert_allclose(s.target, np.clip(far, s.reachable_min, s.reachable_max))


def test_short_input_falls_back_to_unbounded_segmentation(setup):
    Y = setup["Y"].slice(0, 20)  # shorter than half of every fragment
    res = transfer_style(Y, setup["db"], setup["model"], TARGET, clean_feet=False)
    assert res.report.snippets[-1].input_end == 20
    assert any("length bounds" in w for w in res.report.warnings)


def test_skeleton_and_frame_rate_mismatch(setup):
    Y = setup["Y"]
    renamed = Skeleton(
        tuple(dataclasses.replace(j, name=f"x{i}") for i, j in enumerate(Y.skeleton.joints))
    )
    other = dataclasses.replace(Y, skeleton=renamed)
    with pytest.raises(SkeletonMismatch, match="different skeleton"):
        transfer_style(other, setup["db"], setup["model"], TARGET)
    with pytest.raises(SkeletonMismatch, match="frame time"):
        transfer_style(
            dataclasses.replace(Y, frame_time=1 / 60), setup["db"], setup["model"], TARGET
        )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"target": TARGET, "keyframes": [(0.0, (0, 0, 0))]}, "exactly one"),
        ({}, "exactly one"),
        ({"target": (1.0, 2.0)}, "3 finite"),
        ({"target": TARGET, "k_neighbours": 1}, "k_neighbours"),
        ({"target": TARGET, "timing": "fast"}, "timing"),
        ({"target": TARGET, "use_medoids": True}, "medoids"),
        ({"target": TARGET, "contacts": "both"}, "contacts"),
        ({"target": TARGET, "join_frames": 5, "max_join_frames": 2}, "join_frames"),
    ],
)
def test_validation(setup, kwargs, match):
    with pytest.raises(ShapeError, match=match):
        transfer_style(setup["Y"], setup["db"], setup["model"], **kwargs)


def test_build_database_validation(setup):
    db = setup["db"]
    with pytest.raises(ShapeError, match="at least 2"):
        build_database(db.motions[:1], db.effort[:1], db.coefficients[:1])
    with pytest.raises(ShapeError, match="effort"):
        build_database(db.motions[:3], db.effort[:2], db.coefficients[:3])
    renamed = Skeleton(
        tuple(
            dataclasses.replace(j, name=f"x{i}")
            for i, j in enumerate(db.motions[1].skeleton.joints)
        )
    )
    mixed = [db.motions[0], dataclasses.replace(db.motions[1], skeleton=renamed)]
    with pytest.raises(SkeletonMismatch, match="fragment 1"):
        build_database(mixed, db.effort[:2], db.coefficients[:2])


def test_content_labels_learn_a_metric_used_for_the_input(setup):
    db = setup["db"]
    labels = [i.split("_", 1)[0] for i in db.ids]
    with pytest.raises(ShapeError, match="content_labels"):
        build_database(db.motions, db.effort, db.coefficients, content_labels=labels[:-1])
    with pytest.raises(ShapeError, match="not both"):
        build_database(db.motions, db.effort, db.coefficients, ssd_matrix_=db.ssd,
                       content_labels=labels)
    plain = build_database(db.motions[:3], db.effort[:3], db.coefficients[:3],
                           content_labels=["a", "b", "c"])  # no content twice
    assert plain.metric is None
    learned = build_database(db.motions, db.effort, db.coefficients, ids=db.ids,
                             content_labels=labels)
    D = db.features[0].shape[1]
    assert db.metric is None and learned.metric.shape == (D, D)
    for i in range(learned.n_fragments):  # 11 fragments per content: K = 5 stay inside
        assert {labels[j] for j in learned.neighbours(i, 5)} == {labels[i]}
    first = learned.neighbours(0, 14)  # more than the content has: the others come last
    assert [labels[j] == labels[0] for j in first] == [True] * 11 + [False] * 3
    np.testing.assert_allclose(learned.features[0], db.features[0] @ learned.metric)
    res = transfer_style(setup["Y"], learned, setup["model"], TARGET, clean_feet=False)
    # the held-out clips are matched to their own contents, in order
    assert [s.fragment.split("_", 1)[0] for s in res.report.snippets] == list(CONTENTS)
    ends = [s.input_end for s in res.report.snippets]
    assert np.all(np.abs(np.subtract(ends, setup["bounds"][1:])) <= 15)


def test_default_candidates_are_every_fragment_of_the_content(setup, monkeypatch):
    db = setup["db"]
    labels = [i.split("_", 1)[0] for i in db.ids]
    learned = build_database(db.motions, db.effort, db.coefficients, ids=db.ids,
                             content_labels=labels)
    assert [learned.candidate_count(i) for i in range(learned.n_fragments)] == [11] * 33
    assert db.candidate_count(0) == 5  # no content labels: 5 by content SSD
    asked = []
    neighbours = TransferDatabase.neighbours
    monkeypatch.setattr(TransferDatabase, "neighbours",
                        lambda self, i, k: asked.append(k) or neighbours(self, i, k))
    res = transfer_style(setup["Y"], learned, setup["model"], TARGET, clean_feet=False)
    assert asked == [11] * 3  # every snippet searches all 11 takes of its content
    assert all({p.split("_", 1)[0] for p in s.pair} == {s.fragment.split("_", 1)[0]}
               for s in res.report.snippets)
    asked.clear()
    transfer_style(setup["Y"], learned, setup["model"], TARGET, clean_feet=False,
                   k_neighbours=5)
    assert asked == [5] * 3


def test_medoid_segmentation(setup):
    db = setup["db"]
    reps = []
    for c in CONTENTS:
        members = [n for n, i in enumerate(db.ids) if i.startswith(c + "_")]
        sub = db.ssd[np.ix_(members, members)]
        reps.append(members[int(sub.sum(axis=1).argmin())])
    db2 = dataclasses.replace(db, medoids=tuple(reps))
    res = transfer_style(
        setup["Y"], db2, setup["model"], TARGET, use_medoids=True, clean_feet=False
    )
    assert [s.fragment for s in res.report.snippets] == [db.ids[r] for r in reps]


def _write_dataset(root, db, styles) -> list[int]:
    """A DATASET folder of the database fragments in ``styles``, labelled with their
    Effort; returns their indices."""
    (root / "fragments").mkdir(parents=True)
    keep = [n for n, i in enumerate(db.ids) if i.split("_", 1)[1] in styles]
    lines = ["item_id,flow,weight,time,annotator"]
    for n in keep:
        (root / "fragments" / f"{db.ids[n]}.bvh").write_text(bvh.dumps(db.motions[n]))
        e = db.effort[n]
        lines.append(f"{db.ids[n]},{e[0]:.4f},{e[1]:.4f},{e[2]:.4f},sim")
    (root / "labels.csv").write_text("\n".join(lines) + "\n")
    return keep


def test_offline_database_learns_the_metric_from_fragments_csv(setup, tmp_path):
    from app.cli.transfer_cmd import load_fragment_table
    from app.style.transfer.database import database_from_table

    def build_transfer_database(root, basis):
        return database_from_table(load_fragment_table(root, basis))

    db = setup["db"]
    root = tmp_path / "DATASET"
    keep = _write_dataset(root, db, ("happy", "sad", "old"))
    assert build_transfer_database(root, setup["basis"]).metric is None
    meta = ["fragment_id,action,take,performer"]
    meta += [f"{db.ids[n]},{db.ids[n].split('_', 1)[0]},t,p" for n in keep]
    (root / "fragments.csv").write_text("\n".join(meta) + "\n")
    learned = build_transfer_database(root, setup["basis"])
    assert learned.metric is not None and learned.n_fragments == len(keep)


def test_cli_transfer(setup, tmp_path, capsys):
    from app.cli import main

    db = setup["db"]
    root = tmp_path / "DATASET"
    keep = _write_dataset(root, db, ("happy", "sad", "proud", "old", "tired"))
    model_path = tmp_path / "model.joblib"
    joblib.dump({"model": setup["model"], "basis": setup["basis"].to_dict()}, model_path)
    inp = tmp_path / "in.bvh"
    inp.write_text(bvh.dumps(setup["Y"]))
    out = tmp_path / "out.bvh"
    rep = tmp_path / "report.json"
    code = main(
        [
            "transfer",
            str(inp),
            "--dataset",
            str(root),
            "--model",
            str(model_path),
            "--flow",
            "2",
            "--weight",
            "-1",
            "--time",
            "-1.5",
            "-o",
            str(out),
            "--report",
            str(rep),
        ]
    )
    assert code == 0
    captured = capsys.readouterr()
    assert "predicted Effort" in captured.out and "fragment" in captured.out
    assert "%]" in captured.err
    motion = bvh.parse(out.read_text())
    report = json.loads(rep.read_text())
    assert report["output_frames"] == motion.n_frames
    assert [s["input_start"] for s in report["snippets"]][0] == 0
    assert report["snippets"][-1]["input_end"] == setup["Y"].n_frames
    for s in report["snippets"]:
        assert len(s["pair"]) == 2 and set(s["target"]) == {"flow", "weight", "time"}
        assert s["fragment"] in {db.ids[n] for n in keep}
    kf = tmp_path / "kf.json"
    kf.write_text(json.dumps([[0, [2, -1, -1]], [10, [-2, 1, 1]]]))
    code = main(
        [
            "transfer",
            str(inp),
            "--dataset",
            str(root),
            "--model",
            str(model_path),
            "--keyframes",
            str(kf),
            "-o",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    code = main(
        [
            "transfer",
            str(inp),
            "--dataset",
            str(root),
            "--model",
            str(model_path),
            "--flow",
            "2",
            "-o",
            str(out),
        ]
    )
    assert code == 2
    assert "--flow, --weight and --time" in capsys.readouterr().err


def test_parse_keyframes():
    from app.cli.transfer_cmd import parse_keyframes

    assert parse_keyframes("[[0, [1, 2, 3]], [2.5, [0, 0, 0]]]") == [
        (0.0, (1.0, 2.0, 3.0)),
        (2.5, (0.0, 0.0, 0.0)),
    ]
    text = json.dumps({"keyframes": [{"time_s": 1, "flow": 1, "weight": -1, "time": 0.5}]})
    assert parse_keyframes(text) == [(1.0, (1.0, -1.0, 0.5))]
    with pytest.raises(ValueError, match=r"keyframes\[0\]"):
        parse_keyframes('[{"time_s": 1, "flow": 1}]')
    with pytest.raises(ValueError, match="3 Effort"):
        parse_keyframes("[[0, [1, 2]]]")
    with pytest.raises(ValueError, match="not JSON"):
        parse_keyframes("[")


def test_segment_once_then_synthesize_is_transfer_style(setup, result):
    """The preview's two calls are the job's pipeline: same output, any target after one
    segmentation, and a kept eq. 12 grid changes nothing."""
    from app.style.transfer.segmenting import segment_input
    from app.style.transfer.synthesis import synthesize

    segmented = segment_input(setup["Y"], setup["db"])
    grids: dict = {}
    for target in (TARGET, (-1.0, 1.0, -2.0), TARGET):
        split = synthesize(segmented, setup["model"], target, grid_cache=grids)
        whole = result if target is TARGET else transfer_style(
            setup["Y"], setup["db"], setup["model"], target)
        assert np.array_equal(split.motion.rotations, whole.motion.rotations)
        assert [(s.input_start, s.pair, s.alpha) for s in split.report.snippets] == [
            (s.input_start, s.pair, s.alpha) for s in whole.report.snippets]
    assert grids  # filled by the first call, reused by the others
    with pytest.raises(ShapeError, match="exactly one"):
        synthesize(segmented, setup["model"])
