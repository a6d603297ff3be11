"""The BVH the service writes opens in Blender as the same motion.

Blender's own BVH importer (``bpy.ops.import_anim.bvh``, run headless) reads a restyled
motion written by `app.motion.bvh.dumps`; the test compares what Blender poses, frame by
frame, with this project's forward kinematics: the joints, the frame count and rate, and
every joint's world position (Blender's axes: BVH ``(x, y, z)`` is ``(x, -z, y)`` there).
"""

from __future__ import annotations

import json
import subprocess
import textwrap

import numpy as np
import pytest

from app.motion import bvh
from app.motion.interpolation import blend_motions
from app.motion.kinematics import forward_kinematics
from app.style.transfer.feet import foot_cleanup

pytestmark = [pytest.mark.blender, pytest.mark.realdata, pytest.mark.slow]

BLENDER_SCRIPT = textwrap.dedent(
    """
    import builtins, json, sys
    import bpy

    # Debian's Blender 3.4 runs its BVH add-on on Python 3.11, which dropped open()'s "U"
    # mode that the add-on still asks for; reading in plain text mode is what "U" meant.
    _open = builtins.open
    builtins.open = lambda f, mode="r", *a, **k: _open(f, mode.replace("U", ""), *a, **k)

    src, out, frames = sys.argv[sys.argv.index("--") + 1:]
    bpy.ops.import_anim.bvh(
        filepath=src, global_scale=1.0, frame_start=1, use_fps_scale=False,
        update_scene_fps=True, update_scene_duration=True, rotate_mode="NATIVE",
        axis_forward="-Z", axis_up="Y",
    )
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    scene = bpy.context.scene
    result = {
        "bones": [b.name for b in arm.pose.bones],
        "fps": scene.render.fps / scene.render.fps_base,
        "keys": sorted({len(c.keyframe_points) for c in arm.animation_data.action.fcurves}),
        "heads": {},
    }
    for f in map(int, frames.split(",")):
        scene.frame_set(f + 1)
        result["heads"][f] = {b.name: list(arm.matrix_world @ b.head) for b in arm.pose.bones}
    with open(out, "w") as fh:
        json.dump(result, fh)
    """
)


def _blender_pose(blender, path, frames, tmp_path) -> dict:
    script = tmp_path / "import_bvh.py"
    script.write_text(BLENDER_SCRIPT)
    out = tmp_path / "pose.json"
    run = subprocess.run(
        [str(blender), "-b", "--factory-startup", "-noaudio", "--python-exit-code", "1",
         "--python", str(script), "--", str(path), str(out), ",".join(map(str, frames))],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    return json.loads(out.read_text())


def test_a_restyled_walk_opens_in_blender_as_the_same_motion(blender_path, bandai_dir, tmp_path):
    a = bvh.parse((bandai_dir / "dataset-1_walk_normal_001.bvh").read_text())
    b = bvh.parse((bandai_dir / "dataset-1_walk_sad_002.bvh").read_text())
    motion, _, _ = foot_cleanup(blend_motions(a, b, 0.4))  # new rotations on every leg joint
    path = tmp_path / "restyled walk.bvh"
    path.write_text(bvh.dumps(motion))
    written = bvh.parse(path.read_text())  # what Blender reads, at the file's precision
    frames = [0, written.n_frames // 3, written.n_frames - 1]
    got = _blender_pose(blender_path, path, frames, tmp_path)

    names = list(written.skeleton.names)
    joints = [n for n in names if n in got["bones"]]
    assert len(joints) == len(names) or len(got["bones"]) == len(names)
    assert got["keys"] == [written.n_frames]  # a key per frame on every channel
    assert got["fps"] == pytest.approx(written.fps)
    p = forward_kinematics(written)
    size = np.ptp(p[0].reshape(-1, 3), axis=0).max()
    for f in frames:
        ours = np.array([p[f, names.index(n)] for n in joints])
        theirs = np.array([got["heads"][str(f)][n] for n in joints])
        ours_in_blender = np.stack([ours[:, 0], -ours[:, 2], ours[:, 1]], axis=1)
        err = np.linalg.norm(theirs - ours_in_blender, axis=1).max()
        assert err < 1e-4 * size, (f, err, size)
