"""``motionstyle blend`` and ``motionstyle match`` on real and broken files."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from app.cli import main
from app.motion import bvh

WALK_A = "dataset-1_walk_normal_001.bvh"
WALK_B = "dataset-1_walk_angry_001.bvh"
BOW_A = "dataset-1_bow_normal_001.bvh"
BOW_B = "dataset-1_bow_masculinity_001.bvh"


@pytest.mark.realdata
def test_blend_writes_a_readable_bvh(bandai_dir, tmp_path, capsys):
    out = tmp_path / "blend.bvh"
    rc = main(["blend", str(bandai_dir / WALK_A), str(bandai_dir / WALK_B), "--alpha", "0.3",
               "-o", str(out)])  # fmt: skip
    assert rc == 0
    m = bvh.parse(out.read_text())
    a = bvh.parse((bandai_dir / WALK_A).read_text())
    b = bvh.parse((bandai_dir / WALK_B).read_text())
    assert m.n_frames == round(0.7 * a.n_frames + 0.3 * b.n_frames)
    assert m.skeleton.signature() == a.skeleton.signature()
    assert m.frame_time == pytest.approx(a.frame_time)
    assert np.isfinite(m.rotations).all()
    assert f"{m.n_frames} frames" in capsys.readouterr().out


@pytest.mark.realdata
def test_match_prints_groups_and_writes_json(bandai_dir, tmp_path, capsys):
    files = [str(bandai_dir / n) for n in (WALK_A, BOW_A, WALK_B, BOW_B)]
    out = tmp_path / "match.json"
    rc = main(["match", *files, "--clusters", "2", "--json", str(out)])
    assert rc == 0
    captured = capsys.readouterr()
    assert "4 takes, 6 pairs" in captured.out
    assert "group" in captured.out and "medoid" in captured.out
    assert "SSD pairs: 6/6" in captured.err  # progress on stderr
    doc = json.loads(out.read_text())
    assert doc["files"] == files
    D = np.array(doc["ssd"])
    assert D.shape == (4, 4) and np.allclose(D, D.T) and np.all(np.diag(D) == 0)
    groups = sorted(sorted(g) for g in doc["clusters"])
    assert groups == sorted([sorted([files[0], files[2]]), sorted([files[1], files[3]])])
    assert len(doc["labels"]) == 4 and len(doc["medoids"]) == 2


@pytest.mark.realdata
def test_match_quiet_and_automatic_groups(bandai_dir, capsys):
    files = [str(bandai_dir / n) for n in (WALK_A, BOW_A, WALK_B)]
    assert main(["match", *files, "--quiet", "--raw"]) == 0
    assert capsys.readouterr().err == ""


def test_bad_files_exit_2_naming_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT hips\n{\n  OFFSET 0 0\n")
    other = tmp_path / "other.bvh"
    other.write_text("not a bvh")
    assert main(["match", str(bad), str(other)]) == 2
    err = capsys.readouterr().err
    assert "motionstyle match: error:" in err and str(bad) in err and "line" in err
    assert main(["blend", str(tmp_path / "missing.bvh"), str(bad), "--alpha", "0.5",
                 "-o", str(tmp_path / "o.bvh")]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert "missing.bvh" in err and "No such file" in err
    assert not (tmp_path / "o.bvh").exists()


def test_files_outside_the_upload_limits_exit_2(tmp_path, capsys):
    from tests.hostile_bvh import VALID

    fast = tmp_path / "fast.bvh"
    fast.write_text(VALID.replace("Frame Time: 0.0333333", "Frame Time: 0.0001"))
    ok = tmp_path / "ok.bvh"
    ok.write_text(VALID)
    assert main(["match", str(fast), str(ok)]) == 2
    err = capsys.readouterr().err
    assert str(fast) in err and "10000 frames per second, outside the accepted 1 to 1000" in err


def test_match_needs_two_files(tmp_path, capsys):
    one = tmp_path / "a.bvh"
    one.write_text("x")
    assert main(["match", str(one)]) == 2
    assert "at least two" in capsys.readouterr().err


@pytest.mark.realdata
def test_blend_rejects_alpha_out_of_range(bandai_dir, tmp_path, capsys):
    rc = main(["blend", str(bandai_dir / WALK_A), str(bandai_dir / WALK_B), "--alpha", "5",
               "-o", str(tmp_path / "o.bvh")])  # fmt: skip
    assert rc == 2
    assert "alpha" in capsys.readouterr().err


def test_commands_are_registered():
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "--help"], capture_output=True, text=True, check=True
    )
    assert "blend" in out.stdout and "match" in out.stdout
