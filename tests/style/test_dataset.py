import numpy as np
import pytest

from app.folders import dataset as F
from app.motion.errors import SkeletonMismatch
from app.style import dataset as D
from app.style.blend_plan import MIN_BLEND_FRAMES, pairs_within_groups, plan_blends
from app.style.features import build_z
from app.style.simulated import SimulatedAnnotator, label_items

CONTENTS = ("walk", "bow")
STYLES = ("normal", "happy", "sad", "angry")


def make_dataset(root, bandai_dir, n_blends=24, frames=40, seed=0):
    from app.motion import bvh

    for c in CONTENTS:
        for s in STYLES:
            m = bvh.parse((bandai_dir / f"dataset-1_{c}_{s}_001.bvh").read_text())
            F.write_fragment(root, f"{c}_{s}", m.slice(0, frames))
    ds = F.read_dataset(root)
    clusters = [D_ID.index(f.split("_")[0]) for f in ds.fragment_ids]
    F.generate_blends(ds, n_blends, seed=seed, clusters=clusters)
    ann = SimulatedAnnotator(seed=seed)
    rows = label_items(ann, ds.fragments)
    rows += label_items(ann, {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends})
    F.write_labels(root, rows)
    return F.read_dataset(root, check_blend_files=True)


D_ID = list(CONTENTS)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory, bandai_dir):
    return make_dataset(tmp_path_factory.mktemp("ds"), bandai_dir)


def test_blends_csv_round_trip_and_errors():
    rows = [D.BlendRow("b1", "f1", "f2", 0.25), D.BlendRow("b2", "f2", "f1", -0.125)]
    assert D.parse_blends_csv(D.format_blends_csv(rows)) == rows
    with pytest.raises(D.DatasetError, match="line 1: missing column"):
        D.parse_blends_csv("blend_id,fragment_i,alpha\n")
    with pytest.raises(D.DatasetError, match="line 3: alpha 'x' is not a number"):
        D.parse_blends_csv("blend_id,fragment_i,fragment_j,alpha\nb1,a,b,0.1\nb2,a,b,x\n")
    with pytest.raises(D.DatasetError, match="line 3: blend 'b1' already defined on line 2"):
        D.parse_blends_csv("blend_id,fragment_i,fragment_j,alpha\nb1,a,b,0.1\nb1,a,b,0.2\n")


def test_labels_csv_round_trip_and_errors():
    rows = [D.LabelRow("f1", 1.0, -2.0, 3.0, "ann"), D.LabelRow("b1", 0.5, 0.0, -3.0)]
    assert D.parse_labels_csv(D.format_labels_csv(rows)) == rows
    text = "item_id,flow,weight,time\nf1,0,0,0\nf2,0,3.5,0\n"
    with pytest.raises(
        D.DatasetError, match=r"labels.csv line 3: weight = 3.5 is outside \[-3, 3\]"
    ):
        D.parse_labels_csv(text)
    dup = "item_id,flow,weight,time,annotator\nf1,0,0,0,a\nf1,1,1,1,a\nf1,1,1,1,b\n"
    with pytest.raises(D.DatasetError, match="line 3: item 'f1' by annotator 'a' already"):
        D.parse_labels_csv(dup)
    assert len(D.parse_labels_csv(dup.replace("f1,1,1,1,a\n", ""))) == 2


@pytest.mark.realdata
def test_read_dataset_cross_checks(small_dataset, tmp_path):
    ds = small_dataset
    assert len(ds.fragments) == 8 and len(ds.blends) == 24
    assert len(ds.labels) == 32
    root = tmp_path / "bad"
    (root / "fragments").mkdir(parents=True)
    for f in ds.fragment_ids[:2]:
        (root / "fragments" / f"{f}.bvh").write_text(
            (ds.root / "fragments" / f"{f}.bvh").read_text()
        )
    a, b = ds.fragment_ids[:2]
    (root / "blends.csv").write_text(f"blend_id,fragment_i,fragment_j,alpha\nx1,{a},ghost,0.5\n")
    with pytest.raises(
        D.DatasetError, match="names fragment_j 'ghost', but there is no fragments/ghost.bvh"
    ):
        F.read_dataset(root)
    (root / "blends.csv").write_text(f"blend_id,fragment_i,fragment_j,alpha\nx1,{a},{b},0.5\n")
    (root / "labels.csv").write_text("item_id,flow,weight,time\nnobody,0,0,0\n")
    with pytest.raises(D.DatasetError, match="item 'nobody' is neither a fragment nor a blend"):
        F.read_dataset(root)
    (root / "labels.csv").write_text(f"item_id,flow,weight,time\nx1,0,0,0\n{a},1,1,1\n")
    with pytest.raises(D.DatasetError, match=f"fragment '{b}' is not"):
        D.training_arrays(F.read_dataset(root))
    with pytest.raises(D.DatasetError, match="no fragments/ folder"):
        F.read_dataset(tmp_path / "nowhere")


@pytest.mark.realdata
def test_blends_are_content_matched_and_seeded(small_dataset, tmp_path, bandai_dir):
    for b in small_dataset.blends:
        assert b.fragment_i != b.fragment_j
        assert b.fragment_i.split("_")[0] == b.fragment_j.split("_")[0]
        assert -0.25 <= b.alpha <= 1.25
    again = make_dataset(tmp_path / "again", bandai_dir)
    assert again.blends == small_dataset.blends
    assert again.labels == small_dataset.labels


@pytest.mark.realdata
def test_training_arrays_match_build_z(small_dataset):
    ta = D.training_arrays(small_dataset, n_components=2)
    assert ta.Z.shape == (24, 11) and ta.E.shape == (24, 3)
    np.testing.assert_array_equal(ta.Z, build_z(ta.C, ta.E_seed, ta.pairs, ta.alpha))
    effort = {lab.item_id: lab.effort for lab in small_dataset.labels}
    np.testing.assert_allclose(ta.E[0], effort[ta.label_ids[0]])


@pytest.mark.realdata
def test_skeletons_that_cannot_be_blended(small_dataset, tmp_path):
    root = tmp_path / "mixed"
    (root / "fragments").mkdir(parents=True)
    a, b = small_dataset.fragment_ids[:2]
    text = (small_dataset.root / "fragments" / f"{a}.bvh").read_text()
    (root / "fragments" / "one.bvh").write_text(text)
    (root / "fragments" / "two.bvh").write_text(text.replace("Head", "Kopf"))
    ds = F.read_dataset(root)
    with pytest.raises(SkeletonMismatch, match="fragments '(one|two)' and '(one|two)'"):
        F.generate_blends(ds, 1, clusters=[0, 0])


def test_generate_blends_pairs_only_the_same_action(tmp_path):
    """With action names in fragments.csv, fragments pair only with their own action;
    fragments without a name are clustered among themselves."""
    from app.motion import bvh
    from tests.factories import tiny_bvh

    actions = {"a1": "bow", "a2": "bow", "b1": "bye", "b2": "bye", "u1": "", "u2": ""}
    for n, fid in enumerate(actions):
        F.write_fragment(tmp_path, fid, bvh.parse(tiny_bvh(24, seed=n)))
    lines = ["fragment_id,action,take,performer"]
    lines += [f"{f},{a},t,p" for f, a in actions.items()]
    (tmp_path / D.FRAGMENTS_CSV).write_text("\n".join(lines) + "\n")
    ds = F.read_dataset(tmp_path)
    rows = F.generate_blends(ds, 30, seed=1, n_clusters=1, min_frames=2)
    pairs = {frozenset((r.fragment_i, r.fragment_j)) for r in rows}
    assert pairs == {frozenset(p) for p in (("a1", "a2"), ("b1", "b2"), ("u1", "u2"))}
    assert D.content_clusters(
        list(ds.fragments.values()), 1, [actions[f] or None for f in ds.fragment_ids]
    ).tolist() == [0, 0, 1, 1, 2, 2]


def test_folder_blends_are_the_core_plan_and_never_short(tmp_path):
    """The folder adapter plans with the service's planner: its rows are the core plan of
    the within-group pairs and the fragments' lengths; a draw that would give a blend of
    under MIN_BLEND_FRAMES frames is replaced, so every written blend is long enough."""
    from app.motion import bvh
    from tests.factories import tiny_bvh

    frames = {"a1": 40, "a2": 6, "a3": 30}  # extrapolating towards a2 gives short blends
    for n, (fid, t) in enumerate(frames.items()):
        F.write_fragment(tmp_path, fid, bvh.parse(tiny_bvh(t, seed=n)))
    ds = F.read_dataset(tmp_path)
    rows = F.generate_blends(ds, 40, alpha_min=0.0, alpha_max=1.25, seed=2, clusters=[0, 0, 0])
    assert [r.blend_id for r in rows] == [f"blend{k:04d}" for k in range(1, 41)]
    ids = ds.fragment_ids
    pairs = pairs_within_groups([0, 0, 0])
    lengths = [[frames[ids[i]], frames[ids[j]]] for i, j in pairs]
    plan = plan_blends(pairs, 40, 0.0, 1.25, seed=2, lengths=lengths)
    assert plan.n_short > 0
    assert [(r.fragment_i, r.fragment_j, r.alpha) for r in rows] == [
        (ids[i], ids[j], a) for i, j, a in plan.items()
    ]
    again = F.read_dataset(tmp_path, check_blend_files=True)
    assert again.blends == rows
    assert min(again.load_blend(r.blend_id).n_frames for r in rows) >= MIN_BLEND_FRAMES
    more = F.generate_blends(again, 2, seed=5, clusters=[0, 0, 0])  # ids continue
    assert [r.blend_id for r in more] == ["blend0041", "blend0042"]
    assert len(F.read_dataset(tmp_path).blends) == 42


def test_folder_blends_fail_when_every_draw_is_short(tmp_path):
    from app.motion import bvh
    from tests.factories import tiny_bvh

    for n, t in enumerate((40, 5)):
        F.write_fragment(tmp_path, f"f{n}", bvh.parse(tiny_bvh(t, seed=n)))
    ds = F.read_dataset(tmp_path)
    with pytest.raises(D.DatasetError, match="could not draw a blend of at least 8 frames"):
        F.generate_blends(ds, 3, alpha_min=1.0, alpha_max=1.25, clusters=[0, 0])
    assert not (tmp_path / "blends.csv").exists()
