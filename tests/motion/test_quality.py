"""Quality metrics on real takes: contacts, skating, jitter, speed outliers, seed checks."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from app.motion import bvh, pose, quality
from app.motion.errors import MotionError
from app.motion.kinematics import forward_kinematics
from app.motion.skeleton import Joint, Motion, Skeleton

NAMES = ["walk_normal_001", "walk_happy_001", "bow_normal_001", "bow_proud_001",
         "run_normal_001", "guide_normal_001"]


@pytest.fixture(scope="module")
def takes(bandai_dir):
    return {n: bvh.parse((bandai_dir / f"dataset-1_{n}.bvh").read_text()) for n in NAMES}


@pytest.fixture(scope="module")
def reports(takes):
    return {n: quality.quality_report(m) for n, m in takes.items()}


def resampled_pose(m: Motion, n: int) -> np.ndarray:
    """Pose array of ``m`` linearly resampled to ``n`` frames (test-local helper)."""
    P = pose.encode(m)
    src = np.linspace(0, m.n_frames - 1, n)
    Q = np.stack([np.interp(src, np.arange(m.n_frames), P[:, c]) for c in range(P.shape[1])],
                 axis=1)
    # per-frame displacement and heading change scale with the frame step
    lay = pose.pose_layout(m.skeleton)
    Q[:, lay.root_columns.start + 1:] *= (m.n_frames - 1) / (n - 1)
    return Q


def naive_blend(a: Motion, b: Motion, alpha: float = 0.5) -> Motion:
    n = (a.n_frames + b.n_frames) // 2
    P = (1 - alpha) * resampled_pose(a, n) + alpha * resampled_pose(b, n)
    return pose.decode(P, a)


def with_root_change(m: Motion, fn) -> Motion:
    tr = m.translations.copy()
    b = pose.body_root(m.skeleton)
    tr[:, b] = fn(tr[:, b])
    return dataclasses.replace(m, translations=tr)


@pytest.mark.realdata
def test_report_is_json_ready_and_finds_bandai_feet(reports):
    r = reports["walk_normal_001"]
    assert r["feet"] == ["Foot_L", "Toes_L", "Foot_R", "Toes_R"]
    json.dumps(r)
    assert 70 < r["scale"] < 100  # cm: hips above the feet' floor
    assert r["n_frames"] == 195 and r["fps"] == pytest.approx(30, rel=1e-5)


@pytest.mark.realdata
def test_contacts_match_what_the_takes_do(reports):
    for name in ("bow_normal_001", "bow_proud_001", "guide_normal_001"):
        assert reports[name]["contact_fraction"] > 0.9, name  # standing in place
        assert reports[name]["foot_skating"] < 2.0, name  # cm/s
    walk = reports["walk_normal_001"]
    assert 0.25 < walk["contact_fraction"] < 0.75  # stance and swing alternate
    assert walk["foot_skating"] < 15.0
    run = reports["run_normal_001"]
    assert run["contact_fraction"] < walk["contact_fraction"]  # flight phases
    assert run["jitter"] > walk["jitter"] > reports["bow_proud_001"]["jitter"]
    for r in reports.values():
        assert r["speed_outliers"] == 0  # clean capture has no speed spikes


@pytest.mark.realdata
def test_skating_measures_a_sliding_body(takes, reports):
    m = takes["bow_normal_001"]
    drift = 20.0  # cm/s along x: the feet slide while planted
    t = np.arange(m.n_frames) * m.frame_time
    slid = with_root_change(m, lambda p: p + np.outer(t * drift, [1.0, 0, 0]))
    r = quality.quality_report(slid)
    assert r["contact_fraction"] > 0.9
    assert r["foot_skating"] == pytest.approx(drift + reports["bow_normal_001"]["foot_skating"],
                                              abs=1.0)
    flagged, reasons = quality.compare_to_seeds(r, [reports["bow_normal_001"],
                                                    reports["bow_proud_001"]])
    assert flagged and any(s.startswith("foot_skating") for s in reasons)


@pytest.mark.realdata
def test_plausible_blends_pass_and_a_misaligned_one_is_flagged(takes, reports):
    bows = ("bow_normal_001", "bow_proud_001")
    for alpha in (0.0, 1.0):  # the ends of the blend are the seeds (resampled)
        r = quality.quality_report(naive_blend(takes[bows[0]], takes[bows[1]], alpha))
        flagged, reasons = quality.compare_to_seeds(r, [reports[n] for n in bows])
        assert not flagged, reasons
    # halfway, legs and root are averaged from poses bowing at different times, so the
    # planted feet slide: foot skating the seeds do not have
    r = quality.quality_report(naive_blend(takes[bows[0]], takes[bows[1]], 0.5))
    flagged, reasons = quality.compare_to_seeds(r, [reports[n] for n in bows])
    assert flagged and any(s.startswith("foot_skating") for s in reasons), reasons
    # a walk blended with a 20% slower copy of itself stays a clean walk
    walk = takes["walk_normal_001"]
    slow = pose.decode(resampled_pose(walk, int(walk.n_frames * 1.2)), walk)
    r = quality.quality_report(naive_blend(walk, slow, 0.5))
    flagged, reasons = quality.compare_to_seeds(r, [reports["walk_normal_001"],
                                                    quality.quality_report(slow)])
    assert not flagged, reasons
    # two walks averaged without time alignment put the steps out of phase: the feet
    # shuffle and hardly plant, which the check catches
    walks = ("walk_normal_001", "walk_happy_001")
    r = quality.quality_report(naive_blend(takes[walks[0]], takes[walks[1]]))
    flagged, reasons = quality.compare_to_seeds(r, [reports[n] for n in walks])
    assert flagged and any(s.startswith("contact_fraction") for s in reasons), reasons


@pytest.mark.realdata
def test_jittery_and_popping_blends_are_flagged(takes, reports):
    seeds = [reports["walk_normal_001"], reports["walk_happy_001"]]
    blend = naive_blend(takes["walk_normal_001"], takes["walk_happy_001"])
    rng = np.random.default_rng(0)
    noisy = dataclasses.replace(blend, rotations=blend.rotations
                                + rng.normal(scale=0.03, size=blend.rotations.shape))
    flagged, reasons = quality.compare_to_seeds(quality.quality_report(noisy), seeds)
    assert flagged and any(s.startswith("jitter") for s in reasons), reasons
    k = blend.n_frames // 2
    popped = with_root_change(blend, lambda p: p + (np.arange(len(p)) >= k)[:, None] * [0, 0, 25.0])
    r = quality.quality_report(popped)
    assert r["speed_outliers"] >= 1
    flagged, reasons = quality.compare_to_seeds(r, seeds)
    assert flagged and any(s.startswith("speed_outlier_fraction") for s in reasons), reasons


def test_metric_functions_on_known_signals():
    fps = 10.0
    t = np.arange(50) / fps
    p = np.zeros((50, 1, 3))
    p[:, 0, 0] = 3.0 * t  # constant velocity: no acceleration
    assert quality.jitter(p, fps) == pytest.approx(0.0, abs=1e-9)
    assert quality.jerk(p, fps) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(quality.joint_speeds(p, fps), 3.0)
    p[:, 0, 1] = 0.5 * 4.0 * t**2  # constant acceleration 4 units/s^2 in y
    assert quality.jitter(p, fps) == pytest.approx(4.0)
    contacts = np.ones((50, 1), dtype=bool)
    np.testing.assert_allclose(quality.foot_skating(p, [0], contacts, fps), 3.0)
    none = np.zeros((50, 1), dtype=bool)
    assert np.isnan(quality.foot_skating(p, [0], none, fps)[0])
    v = np.ones((6, 2))
    v[3, 1] = 10.0
    flags = quality.speed_outliers(v)
    assert flags.sum() == 1 and flags[3, 1]
    assert quality.speed_outliers(v, limit=0.5).all()
    assert quality.jitter(p[:2], fps) == 0.0 and quality.jerk(p[:3], fps) == 0.0


def test_frame_jerk_is_the_mean_joint_jerk_per_frame():
    fps = 10.0
    t = np.arange(20) / fps
    p = np.zeros((20, 2, 3))
    p[:, 0, 0] = 2.0 * t**3  # jerk 12 units/s^3
    p[:, 1, 2] = -(t**3)  # jerk 6 units/s^3, other direction
    fj = quality.frame_jerk(p, fps)
    assert fj.shape == (17,)
    np.testing.assert_allclose(fj, 9.0)
    assert quality.frame_jerk(p[:3], fps).shape == (0,)


def test_foot_fallback_by_shape_and_contacts_on_a_toy():
    skel = Skeleton((
        Joint("pelvis", -1, (0, 0, 0), ("Xposition", "Yposition", "Zposition")),
        Joint("thigh_a", 0, (10, 0, 0)), Joint("shin_a", 1, (0, -40, 0)),
        Joint("sole_a", 2, (0, -40, 0)),
        Joint("thigh_b", 0, (-10, 0, 0)), Joint("shin_b", 4, (0, -40, 0)),
        Joint("sole_b", 5, (0, -40, 0)),
        Joint("torso", 0, (0, 30, 0)), Joint("crown", 7, (0, 30, 0)),
    ))
    assert quality.foot_joints(skel) == (2, 3, 5, 6)
    F = 40
    tr = np.broadcast_to(skel.offsets, (F, 9, 3)).copy()
    tr[:, 0] = [0, 80, 0]
    tr[20:, 0, 1] = 100  # jumps up for the second half
    m = Motion(skel, 0.05, np.zeros((F, 9, 3)), tr)
    r = quality.quality_report(m, feet=[3, 6])
    assert r["feet"] == ["sole_a", "sole_b"]
    assert r["contacts_per_foot"]["sole_a"] == pytest.approx(0.5)
    assert r["scale"] == pytest.approx(90.0)  # median hip height above the floor
    p = forward_kinematics(m)
    c = quality.foot_contacts(p, [3, 6], m.fps, height_tolerance=1.0, speed_limit=1.0)
    assert c[:20].all() and not c[20:].any()


def test_one_contact_detection_for_the_transfer_the_viewer_and_the_gait(takes):
    from app.motion import gait
    from app.services.motion_views import motion_view
    from app.style.transfer.feet import detect_contacts

    m = takes["walk_normal_001"]
    found = quality.detect_foot_contacts(m)
    assert found.feet == quality.foot_joints(m.skeleton, forward_kinematics(m))
    assert found.scale == pytest.approx(quality.figure_scale(m))
    report = quality.quality_report(m)  # the same default thresholds
    assert report["contact_fraction"] == pytest.approx(found.flags.mean())
    feet, flags = detect_contacts(m)  # the transfer's foot clean-up
    assert feet == found.feet and np.array_equal(flags, found.flags)
    view = motion_view(m)  # the viewer's contact rings: the same detection on the ankles
    ankles = tuple(view["foot_joints"].values())
    on_ankles = quality.detect_foot_contacts(m, feet=ankles).flags
    assert on_ankles[:, 0].any() and not on_ankles[:, 0].all()
    for k, side in enumerate(view["foot_joints"]):
        assert view["contacts"][side] == on_ankles[:, k].astype(int).tolist()
    assert gait.gait_events(m).scale == pytest.approx(quality.figure_scale(m, None, ankles))


def test_compare_to_seeds_rules_and_validation():
    base = {"foot_skating": 3.0, "jitter": 500.0, "jerk": 10000.0, "max_joint_speed": 400.0,
            "speed_outlier_fraction": 0.0, "contact_fraction": 0.5, "scale": 80.0}
    other = dict(base, foot_skating=5.0, contact_fraction=0.3)
    assert quality.compare_to_seeds(dict(base), [base, other]) == (False, [])
    bad = dict(base, foot_skating=12.5, contact_fraction=0.05)
    flagged, reasons = quality.compare_to_seeds(bad, [base, other], factor=2.0)
    assert flagged and len(reasons) == 2
    assert reasons[0] == ("foot_skating 12.5 is more than 2 x the seeds' worst 5 (+ 2 slack)")
    assert reasons[1].startswith("contact_fraction 0.05 is less than the seeds' lowest 0.3")
    assert quality.compare_to_seeds(bad, [base, other], factor=3.0) == (False, [])
    with pytest.raises(MotionError):
        quality.compare_to_seeds(base, [])
    with pytest.raises(MotionError):
        quality.compare_to_seeds(base, [base], factor=0.5)
    # slacks of length metrics follow the figure scale: the same reports in metres
    lengths = ("foot_skating", "jitter", "jerk", "max_joint_speed", "scale")

    def metres(r):
        return {k: v / 100 if k in lengths else v for k, v in r.items()}

    flagged, reasons = quality.compare_to_seeds(metres(bad), [metres(base), metres(other)])
    assert flagged and reasons[0] == (
        "foot_skating 0.125 is more than 2 x the seeds' worst 0.05 (+ 0.02 slack)")
    with pytest.raises(MotionError, match="scale"):
        quality.compare_to_seeds(base, [{k: v for k, v in base.items() if k != "scale"}])
    with pytest.raises(MotionError, match="jerk"):
        quality.compare_to_seeds({k: v for k, v in base.items() if k != "jerk"}, [base])
    with pytest.raises(MotionError):
        quality.quality_report("motion")  # type: ignore[arg-type]


def test_short_motions_give_finite_reports():
    skel = Skeleton((Joint("hips", -1, (0, 90, 0), ("Xposition", "Yposition", "Zposition")),
                     Joint("foot_l", 0, (10, -88, 0)), Joint("foot_r", 0, (-10, -88, 0))))
    for F in (1, 2, 3):
        m = Motion(skel, 1 / 30, np.zeros((F, 3, 3)), np.broadcast_to(skel.offsets, (F, 3, 3)))
        r = quality.quality_report(m)
        json.dumps(r)
        assert r["feet"] == ["foot_l", "foot_r"] and r["contact_fraction"] == 1.0
        assert r["jitter"] == 0.0 and r["foot_skating"] == 0.0
        assert all(np.isfinite(v) for v in r.values() if isinstance(v, float))
