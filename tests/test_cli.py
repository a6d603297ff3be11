import subprocess
import sys

from app import __version__
from app.cli import main


def test_version(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert capsys.readouterr().out.strip() == f"motionstyle {__version__}"


def test_help_lists_commands():
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "--help"], capture_output=True, text=True, check=True
    )
    assert "usage: motionstyle" in out.stdout


def _library(root):
    from tests.factories import tiny_bvh

    (root / "day1").mkdir(parents=True)
    (root / "day1" / "ann_walk_01.bvh").write_text(tiny_bvh(12, seed=1))
    (root / "ann_run_02.bvh").write_text(tiny_bvh(12, seed=2))
    (root / "broken.bvh").write_text("HIERARCHY\nROOT\n")
    return root


def _takes(url):
    import sqlalchemy as sa

    from app.db import build_engine

    engine = build_engine(url)
    try:
        with engine.connect() as conn:
            return conn.execute(sa.text(
                "SELECT t.name, f.action FROM takes t LEFT JOIN fragments f ON f.take_id = t.id"
                " ORDER BY t.name")).all()
    finally:
        engine.dispose()


def test_import_a_directory_then_again(tmp_path, capsys):
    root = _library(tmp_path / "lib")
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    argv = ["import", str(root), "--action-regex", r"_(?P<action>[a-z]+)_\d+", "--database", url]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "3 BVH files, 2 imported (0 changed since an earlier import), 0 already imported, " \
        "1 failed" in out
    assert "actions: run 1, walk 1" in out
    assert "failed: broken.bvh: line" in out
    assert "imported 3/3 files" in err  # not a terminal: plain progress lines
    assert [tuple(r) for r in _takes(url)] == [("ann_run_02", "run"), ("ann_walk_01", "walk")]
    assert main(argv) == 0  # nothing new: still a success
    out, _ = capsys.readouterr()
    assert "0 imported (0 changed since an earlier import), 2 already imported, 1 failed" in out
    assert len(_takes(url)) == 2


def test_import_exit_codes(tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "x.bvh").write_text("junk")
    assert main(["import", str(bad), "--database", url]) == 1  # nothing could be imported
    assert main(["import", str(tmp_path / "empty_dir_missing"), "--database", url]) == 2
    assert main(["import", str(bad), "--action-regex", "([a-z]+)", "--database", url]) == 2
    err = capsys.readouterr().err
    assert "is not a directory" in err and "no named group 'action'" in err
    try:
        main(["import", str(bad), "--action-regex", "x", "--actions-csv", "y.csv"])
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("both sources of actions were accepted")
    assert _takes(url) == []
