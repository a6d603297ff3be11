import dataclasses
import json

import pytest

from app.cli import main
from app.folders import dataset as F
from app.style.simulated import SimulatedAnnotator, label_items

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def folder(tmp_path_factory, bandai_dir):
    from app.motion import bvh

    root = tmp_path_factory.mktemp("cli")
    for c in ("walk", "bow"):
        for s in ("normal", "happy", "sad", "angry", "proud"):
            m = bvh.parse((bandai_dir / f"dataset-1_{c}_{s}_001.bvh").read_text())
            F.write_fragment(root, f"{c}_{s}", m.slice(0, 40))
    return root


def test_blends_train_predict_evaluate(folder, capsys, tmp_path):
    assert main(["blends", str(folder), "--count", "30", "--seed", "3", "--content-from-id"]) == 0
    out = capsys.readouterr().out
    assert "wrote 30 blends" in out
    ds = F.read_dataset(folder, check_blend_files=True)
    assert len(ds.blends) == 30
    assert all(b.fragment_i.split("_")[0] == b.fragment_j.split("_")[0] for b in ds.blends)
    ann = SimulatedAnnotator(seed=0)
    rows = label_items(ann, ds.fragments)
    rows += label_items(ann, {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends})
    F.write_labels(folder, rows)

    model = tmp_path / "model.joblib"
    assert main(["train", str(folder), "--model", "krr", "-o", str(model)]) == 0
    assert "trained krr on 30 labelled blends" in capsys.readouterr().out
    b = ds.blends[0]
    args = ["predict", str(model), "--pair", b.fragment_i, b.fragment_j, "--alpha", "0.4"]
    assert main(args + ["--json"]) == 0
    pred = json.loads(capsys.readouterr().out)
    assert set(pred) >= {"flow", "weight", "time"}
    assert all(-4 < pred[f] < 4 for f in ("flow", "weight", "time"))

    report = tmp_path / "report.json"
    plots = tmp_path / "plots"
    args = ["evaluate", str(folder), "--splits", "3", "--test-size", "6", "--cv", "5",
            "--json", str(report), "--plots", str(plots)]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "| Flow MSE |" in out and "Support Vector Regression" in out
    data = json.loads(report.read_text())
    for kind in ("linear", "ridge", "krr", "svr"):
        for f in ("flow", "weight", "time"):
            assert data["methods"][kind][f]["mse_mean"] >= 0
            assert data["methods"][kind][f]["mse_std"] >= 0
    assert data["settings"]["n_splits"] == 3 and data["settings"]["n_test"] == 6
    for png in ("table1.png", "figure1.png"):
        assert (plots / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # one rating per item: no repeats, so the noise floor is unknown
    assert data["headroom"]["factors"]["flow"]["noise_floor"] == "unknown"
    assert "| Flow | unknown |" in out and "share of headroom" in out

    # the same annotator rates 10 blends again (other noise): the floor comes from them
    again = SimulatedAnnotator(seed=1)
    retest = label_items(again, {b.blend_id: ds.load_blend(b.blend_id) for b in ds.blends[:10]})
    F.write_labels(folder, rows + [dataclasses.replace(r, repeat=True) for r in retest])
    assert main(args[:-2]) == 0
    out = capsys.readouterr().out
    data = json.loads(report.read_text())
    head = data["headroom"]
    assert head["noise_floor_source"] == "10 repeated ratings in labels.csv"
    for f in ("flow", "weight", "time"):
        assert 0 < head["factors"][f]["noise_floor"] < 0.3
        for kind in ("ridge", "krr", "svr"):
            m = head["factors"][f]["methods"][kind]
            assert m["headroom_share"] is not None and m["verdict"]


def test_clear_errors(folder, capsys, tmp_path):
    assert main(["predict", str(tmp_path / "missing.joblib"), "--pair", "a", "b",
                 "--alpha", "0"]) == 2  # fmt: skip
    assert "error" in capsys.readouterr().err
    bad = tmp_path / "bad"
    (bad / "fragments").mkdir(parents=True)
    for p in sorted((folder / "fragments").glob("*.bvh"))[:3]:
        (bad / "fragments" / p.name).write_text(p.read_text())
    ids = [p.stem for p in sorted((bad / "fragments").glob("*.bvh"))]
    (bad / "labels.csv").write_text(f"item_id,flow,weight,time\n{ids[0]},0,4,0\n")
    assert main(["train", str(bad), "-o", str(tmp_path / "m.joblib")]) == 2
    assert "weight = 4 is outside [-3, 3]" in capsys.readouterr().err
    rows = "".join(f"b{k},{ids[0]},{ids[1]},0.{k}\n" for k in range(5))
    (bad / "blends.csv").write_text("blend_id,fragment_i,fragment_j,alpha\n" + rows)
    labels = "".join(f"{i},0,0,0\n" for i in ids) + "".join(f"b{k},1,1,1\n" for k in range(5))
    (bad / "labels.csv").write_text("item_id,flow,weight,time\n" + labels)
    assert main(["train", str(bad), "-o", str(tmp_path / "m.joblib")]) == 2
    assert "5 labelled blends are fewer than the 10 cross-validation folds" in (
        capsys.readouterr().err
    )
