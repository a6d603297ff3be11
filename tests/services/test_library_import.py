"""Library import service: actions from a regex or a CSV, bad files, resuming, skeletons."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.errors import InvalidInput
from app.services.library import (
    ActionRule,
    count_bvh_files,
    import_library,
    iter_bvh_files,
    parse_limits,
)
from app.settings import Settings
from app.tables import Fragment, Label, LibraryFile, SkeletonRow, Take
from tests.factories import tiny_bvh
from tests.hostile_bvh import mutation_cases, structural_cases

LIMITS = parse_limits(Settings(environment="test", secret_key="x" * 40, seed_demo=False))
REGEX = r"(?P<performer>[a-z]+)_(?P<action>[a-z-]+)_\d+\.bvh$"


def _write(root: Path, files: dict[str, str | bytes]) -> None:
    for rel, content in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, str):
            path.write_text(content, encoding="utf-8")
        else:
            path.write_bytes(content)


def _count(session, model, *where) -> int:
    return session.scalar(select(func.count()).select_from(model).where(*where))


def _library(session, root: Path) -> list[tuple[str, str | None, str]]:
    """(relative path, action, take name) of every recorded file."""
    rows = session.execute(
        select(LibraryFile.path, LibraryFile.action, Take.name)
        .join(Take, Take.id == LibraryFile.take_id)
        .where(LibraryFile.root == str(root.resolve()))
        .order_by(LibraryFile.path)
    ).all()
    return [tuple(r) for r in rows]


@pytest.fixture
def lib(tmp_path) -> Path:
    root = tmp_path / "lib"
    _write(root, {
        "anna_walk_001.bvh": tiny_bvh(12, seed=1),
        "anna_run-fast_002.bvh": tiny_bvh(14, seed=2),
        "day2/bob_walk_003.bvh": tiny_bvh(16, seed=3),
        "day2/notes.txt": "not motion",
        "day2/unnamed.BVH": tiny_bvh(10, seed=4),
    })
    return root


def test_the_walk_is_sorted_recursive_and_only_bvh(lib):
    files = list(iter_bvh_files(lib))
    assert files == ["anna_run-fast_002.bvh", "anna_walk_001.bvh", "day2/bob_walk_003.bvh",
                     "day2/unnamed.BVH"]
    assert count_bvh_files(lib) == 4


def test_actions_and_performers_from_the_regex(session, lib):
    rule = ActionRule.build(action_regex=REGEX)
    result = import_library(session, lib, rule=rule, limits=LIMITS, batch_files=2)
    assert (result.found, result.imported, result.skipped, result.failed) == (4, 4, 0, 0)
    assert result.actions == {"run-fast": 1, "walk": 2}
    assert (result.unmatched, result.unmatched_files) == (1, ["day2/unnamed.BVH"])
    assert _library(session, lib) == [
        ("anna_run-fast_002.bvh", "run-fast", "anna_run-fast_002"),
        ("anna_walk_001.bvh", "walk", "anna_walk_001"),
        ("day2/bob_walk_003.bvh", "walk", "bob_walk_003"),
        ("day2/unnamed.BVH", None, "unnamed"),
    ]
    frags = session.execute(
        select(Take.name, Take.performer, Fragment.action, Fragment.start, Fragment.end,
               Take.n_frames).join(Fragment, Fragment.take_id == Take.id).order_by(Take.name)
    ).all()
    assert [tuple(f) for f in frags] == [
        ("anna_run-fast_002", "anna", "run-fast", 0, 14, 14),
        ("anna_walk_001", "anna", "walk", 0, 12, 12),
        ("bob_walk_003", "bob", "walk", 0, 16, 16),
    ]
    assert _count(session, Take) == 4  # the file without an action is a take, no fragment
    # each fragment has its machine estimate, as every created fragment does
    assert _count(session, Label, Label.source == "estimate") == 3
    stored = session.scalar(select(Take.original_bvh).where(Take.name == "anna_walk_001"))
    assert stored == (lib / "anna_walk_001.bvh").read_bytes()


def test_the_regex_is_checked_up_front():
    with pytest.raises(InvalidInput, match="no named group 'action'"):
        ActionRule.build(action_regex=r"dataset-1_([a-z]+)_")
    with pytest.raises(InvalidInput, match="not a regular expression") as err:
        ActionRule.build(action_regex=r"(?P<action>[a-z")
    assert err.value.code == "bad_action_regex"
    with pytest.raises(InvalidInput, match="not both"):
        ActionRule.build(action_regex=REGEX, actions_csv=Path("x.csv"))


def test_actions_from_a_csv(session, lib, tmp_path):
    table = tmp_path / "actions.csv"
    table.write_text("file,action\n./anna_walk_001.bvh,stroll\nday2\\unnamed.BVH, wave \n"
                     "missing.bvh,jump\n", encoding="utf-8")
    result = import_library(
        session, lib, rule=ActionRule.build(actions_csv=table), limits=LIMITS
    )
    assert result.imported == 4
    assert result.actions == {"stroll": 1, "wave": 1}
    assert result.unmatched_files == ["anna_run-fast_002.bvh", "day2/bob_walk_003.bvh"]
    bad = tmp_path / "bad.csv"
    bad.write_text("a.bvh,walk,extra\n", encoding="utf-8")
    with pytest.raises(InvalidInput, match="line 1: expected 2 columns"):
        ActionRule.build(actions_csv=bad)
    with pytest.raises(InvalidInput, match="cannot read the actions CSV"):
        ActionRule.build(actions_csv=tmp_path / "none.csv")


def test_bad_files_are_listed_and_skipped(session, tmp_path):
    root = tmp_path / "lib"
    hostile = [c for c in structural_cases() if len(c.text) < 200_000][:12]
    refused = mutation_cases(40, seed=3)
    files: dict[str, str | bytes] = {f"bad/s{i:02d}.bvh": c.text for i, c in enumerate(hostile)}
    files.update({
        "good_walk_1.bvh": tiny_bvh(12, seed=1),
        "empty.bvh": b"",
        "utf16.bvh": tiny_bvh(12, seed=2).encode("utf-16"),
        "gone.bvh": tiny_bvh(12, seed=3),
        "zz_good_run_2.bvh": tiny_bvh(12, seed=4),
    })
    files.update({f"mut/m{i:02d}.bvh": c.text.encode("utf-8", "surrogatepass")
                  for i, c in enumerate(refused)})
    _write(root, files)

    def remove_a_file(done, total):  # a file vanishes after its directory was listed
        if done == 5:  # the first batch: bad/s00..s04
            (root / "gone.bvh").unlink()

    result = import_library(session, root, rule=ActionRule.build(action_regex=REGEX),
                            limits=LIMITS, batch_files=5, progress=remove_a_file)
    failed = {f.path: f.error for f in result.failures}
    assert result.found == len(files)
    assert result.imported + result.failed == result.found
    assert {f"bad/s{i:02d}.bvh" for i in range(len(hostile))} <= set(failed)
    assert failed["empty.bvh"] == "the file is empty"
    assert failed["utf16.bvh"].startswith("line 1")
    assert failed["gone.bvh"].startswith("cannot read the file")
    assert all(error for error in failed.values())
    # the good files are in, the rest (some mutations parse) are each a take or a failure
    assert {"good_walk_1.bvh", "zz_good_run_2.bvh"} <= {p for p, _, _ in _library(session, root)}
    assert _count(session, LibraryFile) == result.imported == _count(session, Take)
    assert result.failed == len(failed)


def test_a_second_run_imports_only_new_and_changed_files(session, lib):
    rule = ActionRule.build(action_regex=REGEX)
    first = import_library(session, lib, rule=rule, limits=LIMITS)
    assert first.imported == 4
    _write(lib, {"new/cara_jump_004.bvh": tiny_bvh(12, seed=9)})
    (lib / "anna_walk_001.bvh").write_text(tiny_bvh(20, seed=7), encoding="utf-8")
    second = import_library(session, lib, rule=rule, limits=LIMITS)
    assert (second.found, second.imported, second.changed, second.skipped) == (5, 2, 1, 3)
    assert second.actions == {"jump": 1, "run-fast": 1, "walk": 2}
    assert _count(session, LibraryFile) == 5
    assert _count(session, Take) == 6  # the changed file's earlier take stays
    row = session.scalar(select(LibraryFile).where(LibraryFile.path == "anna_walk_001.bvh"))
    assert session.get(Take, row.take_id).n_frames == 20
    third = import_library(session, lib, rule=rule, limits=LIMITS)
    assert (third.imported, third.skipped) == (0, 5)


def test_a_crash_after_a_batch_then_a_rerun_stores_every_file_once(session, tmp_path):
    root = tmp_path / "lib"
    _write(root, {f"p_walk_{i:03d}.bvh": tiny_bvh(8 + i % 5, seed=i) for i in range(11)})
    calls = []

    class Crash(RuntimeError):
        pass

    def crash(done, total):
        calls.append((done, total))
        if done >= 6:
            raise Crash("the machine went down")

    rule = ActionRule.build(action_regex=REGEX)
    with pytest.raises(Crash):
        import_library(session, root, rule=rule, limits=LIMITS, batch_files=3, progress=crash)
    assert calls == [(0, 11), (3, 11), (6, 11)]
    session.rollback()
    assert _count(session, LibraryFile) == 6 == _count(session, Take)
    result = import_library(session, root, rule=rule, limits=LIMITS, batch_files=3)
    assert (result.imported, result.skipped) == (5, 6)
    paths = [p for p, _, _ in _library(session, root)]
    assert paths == sorted(f"p_walk_{i:03d}.bvh" for i in range(11))
    assert _count(session, Take) == 11 == _count(session, Fragment)
    names = session.scalars(select(Take.name)).all()
    assert len(set(names)) == len(names)


def test_a_batch_is_atomic(session, tmp_path):
    """An error while a batch is stored leaves none of its files recorded."""
    root = tmp_path / "lib"
    _write(root, {f"p_walk_{i}.bvh": tiny_bvh(10, seed=i) for i in range(4)})
    long_name = "x" * 300  # over Fragment.action's 128 characters: truncated, stored
    rule = ActionRule(table={"p_walk_0.bvh": long_name})
    import_library(session, root, rule=rule, limits=LIMITS, batch_files=2)
    assert session.scalar(select(Fragment.action)) == "x" * 128
    # a take of a batch fails to store (created_by_id names no user): nothing of it stays
    _write(root, {"q_walk_9.bvh": tiny_bvh(10, seed=9), "q_walk_8.bvh": tiny_bvh(10, seed=8)})
    with pytest.raises(Exception) as err:
        import_library(session, root, rule=rule, limits=LIMITS, created_by_id=999_999)
    assert "foreign key" in str(err.value).lower()
    session.rollback()
    assert _count(session, LibraryFile) == 4 == _count(session, Take)


def test_skeleton_groups(session, tmp_path):
    root = tmp_path / "lib"
    five = ("Hips", "Spine", "Chest", "Neck", "Head")
    _write(root, {
        "a_walk_1.bvh": tiny_bvh(10, seed=1),
        "a_walk_2.bvh": tiny_bvh(10, seed=2),
        "b_walk_3.bvh": tiny_bvh(10, seed=3, joints=five),
    })
    result = import_library(session, root, limits=LIMITS)
    groups = sorted((g.takes, g.n_joints) for g in result.skeletons)
    default_joints = session.scalar(
        select(SkeletonRow.n_joints).join(Take, Take.skeleton_id == SkeletonRow.id)
        .where(Take.name == "a_walk_1"))
    assert groups == sorted([(2, default_joints), (1, 5)])
    assert {g.skeleton_id for g in result.skeletons} == set(session.scalars(
        select(Take.skeleton_id)))
    assert result.actions == {} and result.unmatched == 3


def test_links_outside_the_confinement_are_not_followed(session, tmp_path):
    outside = tmp_path / "elsewhere"
    _write(outside, {"o_walk_1.bvh": tiny_bvh(10, seed=1)})
    root = tmp_path / "lib"
    _write(root, {"in_walk_2.bvh": tiny_bvh(10, seed=2)})
    (root / "link_walk_3.bvh").symlink_to(outside / "o_walk_1.bvh")
    (root / "dirlink").symlink_to(outside, target_is_directory=True)
    assert list(iter_bvh_files(root)) == ["in_walk_2.bvh", "link_walk_3.bvh"]
    assert list(iter_bvh_files(root, confine_to=root)) == ["in_walk_2.bvh"]
    result = import_library(session, root, limits=LIMITS, confine_to=root)
    assert (result.found, result.imported) == (1, 1)


def test_not_a_directory(session, tmp_path):
    with pytest.raises(InvalidInput, match="is not a directory"):
        import_library(session, tmp_path / "none", limits=LIMITS)
    assert _count(session, Take) == 0


def test_real_bandai_takes_in_place(session, bandai_dir, tmp_path):
    names = sorted(p.name for p in bandai_dir.glob("dataset-1_*_00[12].bvh"))[:3]
    root = tmp_path / "lib"
    root.mkdir()
    for name in names:
        shutil.copyfile(bandai_dir / name, root / name)
    rule = ActionRule.build(action_regex=r"dataset-1_(?P<action>[a-z-]+)_")
    result = import_library(session, root, rule=rule, limits=LIMITS)
    assert (result.found, result.imported, result.failed) == (3, 3, 0)
    expected: dict[str, int] = {}
    for name in names:
        action = name.split("_")[1]
        expected[action] = expected.get(action, 0) + 1
    assert result.actions == expected
    assert len(result.skeletons) == 1 and result.skeletons[0].takes == 3
    assert result.skeletons[0].n_joints == session.scalar(select(SkeletonRow.n_joints))
