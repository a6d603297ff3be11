"""BVH reader and writer: layouts, errors with line numbers, round trips, fuzzing."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.motion import bvh
from app.motion.errors import BVHError, MotionError
from app.motion.kinematics import forward_kinematics
from app.motion.rotations import EULER_ORDERS, euler_to_matrix, expmap_to_matrix
from app.motion.skeleton import Joint, Motion, Skeleton

# ------------------------------------------------------------------ helpers

TINY = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT Leg
  {
    OFFSET 3 -2 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    End Site
    {
      OFFSET 0 -8 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
1 90 2 0 0 0 10 20 30 -5 5 0
2 91 3 10 0 0 11 21 31 -6 6 1
3 92 4 20 0 0 12 22 32 -7 7 2
"""


def build_bvh(
    joints: list[tuple[str, int, tuple, tuple, tuple | None]],
    values: np.ndarray,
    *,
    frame_time: float = 1 / 30,
    indent: str = "\t",
    newline: str = "\n",
    sep: str = " ",
) -> str:
    """BVH text for joints ``(name, parent, offset, channels, end_site)`` in DFS order."""
    lines: list[str] = ["HIERARCHY"]
    kids: dict[int, list[int]] = {i: [] for i in range(len(joints))}
    for i, (_, par, *_rest) in enumerate(joints):
        if par >= 0:
            kids[par].append(i)

    def emit(i: int, depth: int) -> None:
        name, par, off, chans, end = joints[i]
        ind = indent * depth
        lines.append(f"{ind}{'ROOT' if par < 0 else 'JOINT'} {name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}{indent}OFFSET{sep}{sep.join(repr(float(x)) for x in off)}")
        lines.append(f"{ind}{indent}CHANNELS {len(chans)} {' '.join(chans)}")
        for k in kids[i]:
            emit(k, depth + 1)
        if end is not None:
            lines.extend([f"{ind}{indent}End Site", f"{ind}{indent}{{",
                          f"{ind}{indent * 2}OFFSET {' '.join(repr(float(x)) for x in end)}",
                          f"{ind}{indent}}}"])
        lines.append(f"{ind}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {frame_time!r}"]
    lines += [sep.join(repr(float(v)) for v in row) for row in values]
    return newline.join(lines) + newline


def error_of(text: str, **kw) -> BVHError:
    with pytest.raises(BVHError) as info:
        bvh.parse(text, **kw)
    return info.value


def local_matrices(motion: Motion) -> np.ndarray:
    return expmap_to_matrix(motion.rotations)


# ------------------------------------------------------------------ reading


def test_tiny_file_values_and_conventions():
    m = bvh.parse(TINY)
    assert m.skeleton.names == ("Hips", "Spine", "Leg")
    assert m.skeleton.parents.tolist() == [-1, 0, 0]
    assert m.n_frames == 3 and m.frame_time == pytest.approx(0.0333333)
    assert m.skeleton.joints[1].end_site == (0.0, 5.0, 0.0)
    assert m.skeleton.joints[0].rotation_order == "ZXY"
    # position channels replace the OFFSET
    np.testing.assert_allclose(m.translations[:, 0], [[1, 90, 2], [2, 91, 3], [3, 92, 4]])
    np.testing.assert_allclose(m.translations[:, 1], np.tile([0, 10, 0], (3, 1)))
    # rotations are intrinsic in channel order: R = Rz @ Rx @ Ry for "Z X Y"
    R = local_matrices(m)
    np.testing.assert_allclose(R[:, 1], euler_to_matrix(
        [[10, 20, 30], [11, 21, 31], [12, 22, 32]], "ZXY", degrees=True), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], euler_to_matrix(
        [[-5, 5, 0], [-6, 6, 1], [-7, 7, 2]], "XYZ", degrees=True), atol=1e-12)
    np.testing.assert_allclose(R[:, 0, 1, 1], np.cos(np.deg2rad([0, 10, 20])), atol=1e-12)


@pytest.mark.parametrize("order", EULER_ORDERS)
def test_every_rotation_order(order):
    rng = np.random.default_rng(7)
    chans = ("Xposition", "Yposition", "Zposition") + tuple(f"{a}rotation" for a in order)
    joints = [("root", -1, (0, 0, 0), chans, None),
              ("child", 0, (0, 1, 0), tuple(f"{a}rotation" for a in order), (0, 1, 0))]
    vals = np.concatenate([rng.uniform(-50, 50, (5, 3)), rng.uniform(-180, 180, (5, 6))], axis=1)
    m = bvh.parse(build_bvh(joints, vals))
    R = local_matrices(m)
    np.testing.assert_allclose(R[:, 0], euler_to_matrix(vals[:, 3:6], order, degrees=True),
                               atol=1e-12)
    np.testing.assert_allclose(R[:, 1], euler_to_matrix(vals[:, 6:9], order, degrees=True),
                               atol=1e-12)
    again = bvh.parse(bvh.dumps(m))
    np.testing.assert_allclose(local_matrices(again), R, atol=1e-7)


def test_layout_variations_give_identical_motion():
    base = bvh.parse(TINY)
    variants = [
        TINY.replace("\n", "\r\n"),
        TINY.replace("\n", "\r"),
        TINY.replace("  ", "\t"),
        "\ufeff" + TINY,
        re.sub(r" ", "   \t ", TINY).replace("End   \t Site", "End Site"),
        TINY.replace("Frames: 3", "Frames:3").replace("Frame Time: ", "Frame Time:\t"),
        TINY.replace("MOTION\n", "MOTION\n\n").replace("\n1 90", "\n\n  1 90  "),
        TINY.replace("CHANNELS", "channels").replace("Xrotation", "XROTATION"),
        "\n\n" + TINY + "\n\n\n",
        TINY.replace("End Site", "End Site Spine_end", 1),  # named End Site (ignored)
        TINY.replace("  {\n    OFFSET 0 10 0", "  { OFFSET 0 10 0"),  # tokens on one line
    ]
    for text in variants:
        m = bvh.parse(text)
        assert m.skeleton == base.skeleton
        np.testing.assert_array_equal(m.rotations, base.rotations)
        np.testing.assert_array_equal(m.translations, base.translations)


def test_three_channel_root_and_channel_subsets():
    joints = [("root", -1, (1, 2, 3), ("Yrotation", "Xrotation", "Zrotation"), None),
              ("slide", 0, (0, 4, 0), ("Yposition",), None),
              ("hinge", 1, (0, 4, 0), ("Xrotation",), (0, 1, 0)),
              ("static", 2, (0, 1, 0), (), (0, 1, 0))]
    vals = np.array([[10.0, 20, 30, 7, 45], [11, 21, 31, 8, -45]])
    m = bvh.parse(build_bvh(joints, vals))
    np.testing.assert_allclose(m.translations[:, 0], [[1, 2, 3]] * 2)  # OFFSET, no channels
    np.testing.assert_allclose(m.translations[:, 1], [[0, 7, 0], [0, 8, 0]])
    R = local_matrices(m)
    np.testing.assert_allclose(R[:, 2], euler_to_matrix([[45, 0, 0], [-45, 0, 0]], "XYZ",
                                                        degrees=True), atol=1e-12)
    np.testing.assert_allclose(R[:, 3], np.tile(np.eye(3), (2, 1, 1)), atol=1e-15)
    text = bvh.dumps(m)
    assert "CHANNELS 1 Yposition" in text and "CHANNELS 1 Xrotation" in text
    back = bvh.parse(text)
    np.testing.assert_allclose(bvh.channel_values(back), vals, atol=1e-6)


def test_rotations_are_continuous_over_time():
    # a root spinning about Y by 30 degrees a frame for two full turns
    yaw = np.arange(25) * 30.0
    yaw = (yaw + 180) % 360 - 180  # written wrapped, as exporters do
    vals = np.zeros((25, 6))
    vals[:, 5] = yaw
    joints = [("root", -1, (0, 0, 0), ("Xposition", "Yposition", "Zposition", "Zrotation",
                                       "Xrotation", "Yrotation"), (0, 1, 0))]
    m = bvh.parse(build_bvh(joints, vals))
    e = m.rotations[:, 0]
    np.testing.assert_allclose(np.diff(e[:, 1]), np.deg2rad(30.0), atol=1e-12)
    np.testing.assert_allclose(e[:, [0, 2]], 0.0, atol=1e-12)


# ------------------------------------------------------------------ errors


def frame_line(text: str, k: int) -> int:
    """1-based line number of frame k (0-based) in ``text``."""
    lines = text.splitlines()
    return lines.index("Frame Time: 0.0333333") + 2 + k


@pytest.mark.parametrize(
    ("mutate", "pattern", "line"),
    [
        (lambda t: t.rsplit("\n", 2)[0] + "\n", r"truncated motion: 'Frames:' says 3", 29),
        (lambda t: t.replace("2 91 3 10 0 0", "2 91 3 10 0"), r"frame 2 has 11 values, "
         "expected 12", 29),
        (lambda t: t.replace("2 91 3 10 0 0", "2 91 3 10 0 0 0"), r"frame 2 has 13 values", 29),
        (lambda t: t.replace("Zrotation Xrotation Yrotation\n    End",
                             "Zrotation Wrotation Yrotation\n    End"),
         r"unknown channel 'Wrotation' on joint 'Spine'", 9),
        (lambda t: t.replace("2 91 3 10", "2 9x1 3 10"), r"non-numeric value '9x1'", 29),
        (lambda t: t.replace("2 91 3 10", "2 nan 3 10"), r"non-finite value 'nan' in frame 2, "
         "channel 2", 29),
        (lambda t: t.replace("3 92 4 20", "3 92 inf 20"), r"non-finite value 'inf'", 30),
        (lambda t: t.replace("Frames: 3", "Frames: 0"), r"0 frames", 26),
        (lambda t: t.replace("Frames: 3", "Frames: three"), r"integer", 26),
        (lambda t: t.replace("Frames: 3\n", ""), r"expected 'Frames: N'", 26),
        (lambda t: t.replace("Frame Time: 0.0333333\n", ""), r"expected 'Frame Time: x'", 27),
        (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: 0"), r"> 0", 27),
        (lambda t: t.replace("Frame Time: 0.0333333", "Frame Time: -1"), r"> 0", 27),
        (lambda t: t.replace("  }\n  JOINT Leg", "  JOINT Leg"),
         r"'Hips' \(line 2\) is not closed.*unbalanced", 23),
        (lambda t: t.replace("}\nMOTION", "}\n}\nMOTION"),
         r"unbalanced braces: '}' after the root", 25),
        (lambda t: t.replace("    OFFSET 0 10 0\n", ""), r"expected OFFSET, found 'CHANNELS'", 8),
        (lambda t: t.replace("OFFSET 0 10 0", "OFFSET 0 ten 0"), r"expected a number", 8),
        (lambda t: t.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation"),
         r"unknown channel 'End'", 10),
        (lambda t: t.replace("CHANNELS 3 Zrotation", "CHANNELS 9 Zrotation"), r"9 channels", 9),
        (lambda t: t.replace("CHANNELS 3 Zrotation Xrotation", "CHANNELS 3 Zrotation Zrotation"),
         r"repeated", 9),
        (lambda t: t.replace("JOINT Leg", "JOINT Spine"), r"duplicate joint name 'Spine'", 15),
        (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), r"expected HIERARCHY", 1),
        (lambda t: t.replace("MOTION", "MOVEMENT"), r"MOVEMENT", 25),
        (lambda t: t.split("MOTION")[0], r"missing MOTION", 24),
        (lambda t: t.replace("  CHANNELS 3 Xrotation Yrotation Zrotation",
                             "  CHANNELS 3 Xrotation Yrotation Zrotation\n    OFFSET 1 1 1"),
         r"unexpected OFFSET in joint 'Leg'", 19),
    ],
)
def test_malformed_input_names_line_and_problem(mutate, pattern, line):
    text = mutate(TINY)
    err = error_of(text)
    assert re.search(pattern, str(err)), str(err)
    assert err.line == line, (str(err), err.line)
    assert str(err).startswith(f"line {line}: ")
    assert isinstance(err, MotionError) and isinstance(err, ValueError)


@pytest.mark.parametrize("token", ["1_000", "0x10", "1,5", "\u0661", "1e", "--1", "1.2.3", "#"])
def test_number_syntax_is_strict(token):
    err = error_of(TINY.replace("2 91 3 10", f"2 {token} 3 10"))
    assert err.line == 29 and f"non-numeric value {token!r}" in str(err)
    err = error_of(TINY.replace("OFFSET 3 -2 0", f"OFFSET 3 {token} 0"))
    assert err.line == 17 and "expected a number" in str(err)


@pytest.mark.parametrize(
    "token", ["1e-320", "5e-324", "\u0661", "\u0660.\u0660\u0663", "1_0", "0x1p-4", "\u0131nf",
              "nan", "inf", "0", "-0.04", ""]
)
def test_frame_time_is_an_ascii_decimal_with_a_finite_rate(token):
    err = error_of(TINY.replace("Frame Time: 0.0333333", f"Frame Time: {token}"))
    assert err.line == 27 and "'Frame Time:'" in str(err), str(err)


def test_frame_rate_range():
    fast = TINY.replace("Frame Time: 0.0333333", "Frame Time: 1e-4")
    assert bvh.parse(fast).fps == pytest.approx(10_000)  # no range given: any finite rate
    err = error_of(fast, fps_range=(1, 1000))
    assert str(err) == ("line 27: 'Frame Time: 1e-4' is 10000 frames per second, outside "
                        "the accepted 1 to 1000")
    slow = TINY.replace("Frame Time: 0.0333333", "Frame Time: 1e308")
    assert bvh.parse(slow).fps == pytest.approx(1e-308)  # finite: only a range refuses it
    assert "1e-308 frames per second, outside" in str(error_of(slow, fps_range=(1, 1000)))
    assert bvh.parse(TINY, fps_range=(30, 30.1)).n_frames == 3
    assert error_of(TINY, fps_range=(1, 29.9)).line == 27


@pytest.mark.parametrize("token", ["\u0663", "\uff13", "1_0", "3.0", "9" * 30])
def test_counts_are_ascii_integers(token):
    err = error_of(TINY.replace("Frames: 3", f"Frames: {token}"))
    assert err.line == 26 and "'Frames:' needs an integer" in str(err)
    err = error_of(TINY.replace("CHANNELS 3 Zrotation", f"CHANNELS {token} Zrotation", 1))
    assert err.line == 9 and "expected a channel count" in str(err)


def test_keywords_are_ascii():
    assert "expected JOINT" in str(error_of(TINY.replace("JOINT Leg", "JO\u0131NT Leg")))


@pytest.mark.parametrize("token", ["1e308", "-1e308", "1000000.5", "-2e6", "1" * 400])
def test_values_beyond_the_magnitude_limit_are_refused(token):
    for row, col in ((0, 0), (2, 7)):  # a root position and a rotation
        lines = TINY.split("\n")
        vals = lines[27 + row].split()
        vals[col] = token
        lines[27 + row] = " ".join(vals)
        err = error_of("\n".join(lines))
        assert err.line == 28 + row, str(err)
        assert "beyond the limit of +-1e+06" in str(err) or "non-finite" in str(err), str(err)
    err = error_of(TINY.replace("OFFSET 3 -2 0", f"OFFSET 3 {token} 0"))
    assert err.line == 17 and "beyond the limit" in str(err) or "must be finite" in str(err)


def test_values_at_the_magnitude_limit_parse():
    text = TINY.replace("1 90 2 0 0 0", "1000000 -1e6 2 0 0 720000").replace(
        "OFFSET 3 -2 0", "OFFSET 1e6 -2 0")
    m = bvh.parse(text)
    assert m.translations[0, 0, 0] == 1e6 and m.skeleton.joints[2].offset[0] == 1e6
    assert np.isfinite(m.rotations).all()


def test_numbers_in_any_standard_notation():
    text = TINY.replace("2 91 3 10 0 0", "+2 9.1E1 3. 1e1 -0 .0")
    m = bvh.parse(text)
    np.testing.assert_array_equal(m.translations[1, 0], [2, 91, 3])
    np.testing.assert_array_equal(m.rotations, bvh.parse(TINY).rotations)


def test_whole_file_errors():
    assert str(error_of("")) == "empty BVH text"
    assert error_of("MOTION\n" + TINY).line == 1  # nothing before MOTION
    assert error_of("  \n\t\r\n").line is None
    err = error_of(TINY, max_bytes=100)
    assert "more than the limit of 100" in str(err) and err.line is None
    err = error_of(TINY, max_frames=2)
    assert "3 frames is more than the limit of 2" in str(err) and err.line == 26
    assert bvh.parse(TINY, max_bytes=len(TINY), max_frames=3).n_frames == 3
    with pytest.raises(BVHError, match="must be a str"):
        bvh.parse(TINY.encode())  # type: ignore[arg-type]
    assert "NUL" in str(error_of(TINY.replace("Spine", "Sp\x00ine")))
    assert "more than one ROOT" in str(error_of(TINY.replace("MOTION", TINY.split("MOTION")[0]
                                                             .replace("HIERARCHY\n", "") +
                                                             "MOTION")))
    assert "more frame lines" in str(error_of(TINY + "4 93 5 30 0 0 12 22 32 -7 7 2\n"))
    assert "no channels" in str(error_of(
        "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 1\n\n"))


def test_doctests():
    import doctest

    from app.motion import errors

    for module in (bvh, errors):
        result = doctest.testmod(module)
        assert result.attempted > 0 and result.failed == 0, module.__name__


def test_error_pickles_with_line():
    import pickle

    err = pickle.loads(pickle.dumps(BVHError("bad", line=3)))
    assert err.line == 3 and str(err) == "line 3: bad"


# ------------------------------------------------------------------ writing


def test_writer_layout_is_standard():
    text = bvh.dumps(bvh.parse(TINY))
    lines = text.split("\n")
    assert lines[:5] == ["HIERARCHY", "ROOT Hips", "{", "\tOFFSET 0 0 0",
                         "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    assert "\tJOINT Spine" in lines and "\t\tEnd Site" in lines and "\t\t\tOFFSET 0 5 0" in lines
    i = lines.index("MOTION")
    assert lines[i - 1] == "}" and lines[i + 1] == "Frames: 3"
    assert lines[i + 2] == "Frame Time: 0.0333333"
    assert len(lines[i + 3].split(" ")) == 12 and text.endswith("\n") and "\r" not in text
    assert "-0.000000" not in text
    assert text.count("{") == text.count("}")


def assert_line_oriented_layout(text: str) -> None:
    """The line structure that line-oriented readers (Blender's importer) rely on."""
    lines = [ln.split() for ln in text.splitlines()]
    assert lines[0] == ["HIERARCHY"]
    i = 1
    while lines[i] != ["MOTION"]:
        head = lines[i]
        if head[0] in ("ROOT", "JOINT"):
            assert len(head) == 2 and lines[i + 1] == ["{"]
            assert lines[i + 2][0] == "OFFSET" and len(lines[i + 2]) == 4
            assert lines[i + 3][0] == "CHANNELS"
            assert len(lines[i + 3]) == 2 + int(lines[i + 3][1])
            i += 4
        elif head == ["End", "Site"]:
            assert lines[i + 1] == ["{"] and lines[i + 2][0] == "OFFSET"
            assert len(lines[i + 2]) == 4 and lines[i + 3] == ["}"]
            i += 4
        else:
            assert head == ["}"], head
            i += 1
    assert lines[i + 1][0] == "Frames:" and len(lines[i + 1]) == 2
    assert lines[i + 2][:2] == ["Frame", "Time:"] and len(lines[i + 2]) == 3
    n_frames = int(lines[i + 1][1])
    assert len(lines) == i + 3 + n_frames


def test_writer_line_structure_for_line_oriented_readers():
    assert_line_oriented_layout(bvh.dumps(bvh.parse(TINY)))
    joints = [("root", -1, (0, 0, 0), ("Yrotation", "Xrotation", "Zrotation"), None),
              ("static", 0, (0, 1, 0), (), (0, 1, 0))]
    text = bvh.dumps(bvh.parse(build_bvh(joints, np.zeros((2, 3)))))
    assert "\tCHANNELS 0\n" in text
    assert_line_oriented_layout(text)


def test_dumps_precision_and_validation():
    m = bvh.parse(TINY)
    assert "90.00 " in bvh.dumps(m, precision=2)
    with pytest.raises(MotionError):
        bvh.dumps(m, precision=-1)
    with pytest.raises(MotionError):
        bvh.dumps("not a motion")  # type: ignore[arg-type]
    spaced = Skeleton((Joint("left hip", -1, (0, 0, 0), ("Xrotation",)),))
    with pytest.raises(MotionError, match="one word"):
        bvh.dumps(Motion(spaced, 0.1, np.zeros((1, 1, 3)), np.zeros((1, 1, 3))))


def test_dumps_of_a_constructed_motion():
    skel = Skeleton((
        Joint("root", -1, (0, 0, 0), ("Xposition", "Yposition", "Zposition",
                                      "Yrotation", "Xrotation", "Zrotation")),
        Joint("arm", 0, (1, 0, 0), ("Zrotation", "Yrotation", "Xrotation"), (1, 0, 0)),
    ))
    rng = np.random.default_rng(3)
    rot = rng.normal(size=(4, 2, 3))
    tr = np.tile([[0.0, 0, 0], [1, 0, 0]], (4, 1, 1))
    tr[:, 0] = rng.normal(size=(4, 3))
    m = Motion(skel, 0.01, rot, tr)
    back = bvh.parse(bvh.dumps(m))
    np.testing.assert_allclose(local_matrices(back), local_matrices(m), atol=1e-7)
    np.testing.assert_allclose(back.translations, m.translations, atol=1e-6)
    np.testing.assert_allclose(forward_kinematics(back), forward_kinematics(m), atol=1e-5)
    assert back.frame_time == 0.01


# ------------------------------------------------------------------ real data


@pytest.mark.realdata
def test_round_trip_every_bandai_file(bandai_dir):
    files = sorted(bandai_dir.glob("*.bvh"))
    assert len(files) == 174
    for path in files:
        first = bvh.parse(path.read_text())
        assert first.n_joints == 22 and first.fps == pytest.approx(30.0, rel=1e-5)
        text = bvh.dumps(first)
        if path.name.endswith("_bow_active_001.bvh"):
            assert_line_oriented_layout(text)
        second = bvh.parse(text)
        assert second.skeleton.signature() == first.skeleton.signature()
        np.testing.assert_allclose(second.skeleton.offsets, first.skeleton.offsets, atol=1e-6)
        np.testing.assert_allclose(second.translations, first.translations, atol=1e-6,
                                   err_msg=path.name)
        np.testing.assert_allclose(second.rotations, first.rotations, atol=1e-6,
                                   err_msg=path.name)
        assert second.frame_time == pytest.approx(first.frame_time, abs=1e-12)


@pytest.mark.realdata
def test_bandai_channel_values_reproduce_the_file(bandai_dir):
    path = bandai_dir / "dataset-1_bow_active_001.bvh"
    text = path.read_text()
    m = bvh.parse(text)
    raw = np.array([ln.split() for ln in text.splitlines()[-m.n_frames:]], dtype=float)
    ours = bvh.channel_values(m)
    # compare as rotations: Euler values may differ by an equivalent representation
    for j in range(m.n_joints):
        cols = slice(6 * j + 3, 6 * j + 6)
        np.testing.assert_allclose(
            euler_to_matrix(ours[:, cols], "ZXY", degrees=True),
            euler_to_matrix(raw[:, cols], "ZXY", degrees=True), atol=1e-9)
    np.testing.assert_allclose(ours[:, 0::6], raw[:, 0::6], atol=1e-12)


@pytest.mark.realdata
def test_parse_speed_on_the_longest_bandai_file(bandai_dir):
    text = (bandai_dir / "dataset-1_dance-short_normal_001.bvh").read_text()
    bvh.parse(text)  # warm the JIT cache
    best = min(_timed(bvh.parse, text) for _ in range(3))
    # measured about 0.05 s on the shared 2-core machine; bound loosely against noise
    assert best < 0.25, f"parsing 1,901 frames took {best:.3f} s"


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


# ------------------------------------------------------------------ fuzzing

AXES_ORDERS = st.sampled_from(EULER_ORDERS)


@st.composite
def bvh_files(draw):
    """A random valid BVH file and its channel values."""
    n = draw(st.integers(1, 6))
    joints = []
    for i in range(n):
        parent = -1 if i == 0 else draw(st.integers(0, i - 1))
        kind = draw(st.sampled_from(["6", "3", "3pos", "subset", "none"]))
        order = draw(AXES_ORDERS)
        rots = tuple(f"{a}rotation" for a in order)
        pos = tuple(f"{a}position" for a in draw(st.permutations("XYZ")))
        if kind == "6":
            chans = draw(st.sampled_from([pos + rots, rots + pos]))
        elif kind == "3":
            chans = rots
        elif kind == "3pos":
            chans = pos
        elif kind == "subset":
            chans = tuple(draw(st.lists(st.sampled_from(pos + rots), min_size=1, max_size=6,
                                        unique=True)))
        else:
            chans = ()
        off = tuple(draw(st.floats(-100, 100, allow_nan=False)) for _ in range(3))
        end = draw(st.none() | st.just((0.0, 1.0, 0.0)))
        joints.append((f"j{i}", parent, off, chans, end))
    # parents must precede children in DFS order: relabel via a DFS from the root
    order, stack = [], [0]
    while stack:
        k = stack.pop()
        order.append(k)
        stack.extend(reversed([c for c in range(n) if joints[c][1] == k]))
    remap = {old: new for new, old in enumerate(order)}
    joints = [(f"j{remap[i]}", remap[joints[i][1]] if joints[i][1] >= 0 else -1,
               *joints[i][2:]) for i in order]
    n_ch = sum(len(j[3]) for j in joints)
    if n_ch == 0:
        joints[0] = (*joints[0][:3], ("Zrotation",), joints[0][4])
        n_ch = 1
    F = draw(st.integers(1, 5))
    vals = np.array(draw(st.lists(st.floats(-360, 360, allow_nan=False), min_size=F * n_ch,
                                  max_size=F * n_ch))).reshape(F, n_ch)
    style = draw(st.sampled_from([("\t", "\n", " "), ("  ", "\r\n", " "), (" ", "\n", "\t"),
                                  ("", "\r\n", "  ")]))
    return build_bvh(joints, vals, indent=style[0], newline=style[1], sep=style[2]), vals


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bvh_files())
def test_fuzz_valid_files_parse_and_round_trip(sample):
    text, vals = sample
    m = bvh.parse(text)
    assert m.n_frames == vals.shape[0]
    again = bvh.parse(bvh.dumps(m))
    assert again.skeleton == m.skeleton
    np.testing.assert_allclose(again.translations, m.translations, atol=1e-6)
    np.testing.assert_allclose(local_matrices(again), local_matrices(m), atol=1e-6)


MUTATIONS = st.sampled_from(["delete_char", "delete_line", "duplicate_line", "insert_token",
                             "replace_token", "truncate", "swap_lines"])
GARBAGE_TOKENS = st.sampled_from(["nan", "inf", "-inf", "1e999", "abc", "{", "}", "JOINT",
                                  "End", "Site", "OFFSET", "CHANNELS", "ROOT", "MOTION",
                                  "Frames:", "Frame", "Time:", "-", "1.2.3", "0x10", "\x00",
                                  "CHANNELS 99", "\u00e9", "99999999999999999999", "-1"])


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(bvh_files(), MUTATIONS, st.integers(0, 10**9), GARBAGE_TOKENS)
def test_fuzz_mutated_files_raise_bvherror_or_parse(sample, mutation, seed, token):
    text, _ = sample
    rng = np.random.default_rng(seed)
    lines = text.splitlines(keepends=True)
    k = int(rng.integers(len(lines)))
    if mutation == "delete_char":
        p = int(rng.integers(len(text)))
        text = text[:p] + text[p + 1:]
    elif mutation == "delete_line":
        text = "".join(lines[:k] + lines[k + 1:])
    elif mutation == "duplicate_line":
        text = "".join(lines[: k + 1] + lines[k:])
    elif mutation == "swap_lines":
        j = int(rng.integers(len(lines)))
        lines[k], lines[j] = lines[j], lines[k]
        text = "".join(lines)
    elif mutation == "insert_token":
        toks = lines[k].split(" ")
        toks.insert(int(rng.integers(len(toks) + 1)), token)
        lines[k] = " ".join(toks)
        text = "".join(lines)
    elif mutation == "replace_token":
        toks = lines[k].split()
        if toks:
            toks[int(rng.integers(len(toks)))] = token
        lines[k] = " ".join(toks) + "\n"
        text = "".join(lines)
    else:
        text = text[: int(rng.integers(len(text)))]
    try:
        m = bvh.parse(text)
    except BVHError as exc:
        assert exc.line is None or exc.line >= 1
        return
    assert isinstance(m, Motion) and np.all(np.isfinite(m.rotations))


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300))
def test_fuzz_garbage_raises_bvherror(text):
    with pytest.raises(BVHError):
        bvh.parse(text)


@settings(max_examples=100, deadline=None)
@given(st.text(alphabet=" \t\r\n{}0123456789.-eE+abcdefghijklmnopqrstuvwxyzHIERARCHYROOTJOINT"
                        "OFFSETCHANNELSMOTIONFrames:Time", max_size=400))
def test_fuzz_bvh_alphabet_soup_raises_bvherror(tail):
    # Without a MOTION keyword no soup is a valid file (even a complete hierarchy is not,
    # see the test below), so every one must be refused, and with a BVHError.
    with pytest.raises(BVHError):
        bvh.parse("HIERARCHY\nROOT a\n{\n" + tail.replace("MOTION", "MOTIO"))


def test_a_complete_hierarchy_without_motion_raises_bvherror():
    text = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Yrotation\n}\n"
    with pytest.raises(BVHError, match="missing MOTION section"):
        bvh.parse(text)
    assert bvh.parse(text + "MOTION\nFrames: 1\nFrame Time: 0.1\n0\n").n_frames == 1
