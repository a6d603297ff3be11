"""factory_boy factories for the service tests (bound to the test's session by
``tests.dbfixtures``; every factory commits, so the app under test sees the rows).

``tiny_bvh(n_frames, seed)`` writes a small valid BVH file (a root with 6 channels and a
chain of joints with 3 rotation channels) whose motion is a smooth random wiggle.
"""

from __future__ import annotations

import hashlib

import factory
import numpy as np
from factory.alchemy import SQLAlchemyModelFactory

from app.motion import bvh
from app.services.skeletons import get_or_create_skeleton, motion_to_npz
from app.tables import Blend, Fragment, Label, Take, User, item_key

_FACTORIES: list[type[SQLAlchemyModelFactory]] = []

TINY_JOINTS = ("Hips", "Spine", "Neck", "Head")


def tiny_bvh(n_frames: int = 12, seed: int = 0, joints: tuple[str, ...] = TINY_JOINTS) -> str:
    """BVH text of a little chain skeleton; different seeds give different motion."""
    rng = np.random.default_rng(seed)
    lines = ["HIERARCHY"]
    depth = 0
    for i, name in enumerate(joints):
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if i == 0 else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        offset = "0 0 0" if i == 0 else "0 10 0"
        lines.append(f"{pad}  OFFSET {offset}")
        if i == 0:
            lines.append(
                f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            )
        else:
            lines.append(f"{pad}  CHANNELS 3 Zrotation Xrotation Yrotation")
        depth += 1
    pad = "  " * depth
    lines += [f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET 0 5 0", f"{pad}}}"]
    for d in range(depth - 1, -1, -1):
        lines.append("  " * d + "}")
    n_channels = 6 + 3 * (len(joints) - 1)
    t = np.linspace(0.0, 1.0, n_frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, n_channels)
    amp = rng.uniform(2.0, 20.0, n_channels)
    values = amp * np.sin(2 * np.pi * t + phase)
    values[:, 1] += 90.0  # root height
    lines += ["MOTION", f"Frames: {n_frames}", "Frame Time: 0.033333"]
    lines += [" ".join(f"{v:.4f}" for v in row) for row in values]
    return "\n".join(lines) + "\n"


def bind(session) -> None:
    """Make every factory use ``session`` (None unbinds)."""
    for cls in _FACTORIES:
        cls._meta.sqlalchemy_session = session


class _Base(SQLAlchemyModelFactory):
    class Meta:
        abstract = True
        sqlalchemy_session = None
        sqlalchemy_session_persistence = "commit"

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        _FACTORIES.append(cls)


class UserFactory(_Base):
    class Meta:
        model = User

    name = factory.Sequence(lambda n: f"user{n}")
    role = "expert"


class TakeFactory(_Base):
    """A take from :func:`tiny_bvh`; pass ``bvh_text`` to use other text."""

    class Meta:
        model = Take
        exclude = ("seed", "frames")

    seed = factory.Sequence(lambda n: n)
    frames = 12
    bvh_text = factory.LazyAttribute(lambda o: tiny_bvh(o.frames, o.seed))
    name = factory.Sequence(lambda n: f"take{n}")
    performer = "performer"
    description = ""
    source = "upload"

    @classmethod
    def _create(cls, model_class, *args, **kwargs):
        session = cls._meta.sqlalchemy_session
        text = kwargs.pop("bvh_text", None)
        if text is None:
            text = tiny_bvh()
        motion = bvh.parse(text)
        skeleton = get_or_create_skeleton(session, motion.skeleton)
        original = text.encode("utf-8")
        take = model_class(
            fps=motion.fps,
            frame_time=motion.frame_time,
            n_frames=motion.n_frames,
            skeleton_id=skeleton.id,
            original_bvh=original,
            motion_npz=motion_to_npz(motion),
            content_hash=hashlib.sha256(original).hexdigest(),
            **kwargs,
        )
        session.add(take)
        session.commit()
        return take



class FragmentFactory(_Base):
    class Meta:
        model = Fragment
        exclude = ("take",)

    take = factory.SubFactory(TakeFactory)
    take_id = factory.LazyAttribute(lambda o: o.take.id)
    start = 0
    end = factory.LazyAttribute(lambda o: o.take.n_frames)
    action = "walk"
    cluster = None


class BlendFactory(_Base):
    """A blend whose stored motion is fragment i's motion (enough for API tests)."""

    class Meta:
        model = Blend
        exclude = ("fragment_i", "fragment_j")

    fragment_i = factory.SubFactory(FragmentFactory)
    fragment_j = factory.SubFactory(FragmentFactory)
    fragment_i_id = factory.LazyAttribute(lambda o: o.fragment_i.id)
    fragment_j_id = factory.LazyAttribute(lambda o: o.fragment_j.id)
    alpha = 0.5
    seed = factory.Sequence(lambda n: n)
    method = "space_time"
    n_frames = factory.LazyAttribute(lambda o: o.fragment_i.end - o.fragment_i.start)
    quality = factory.LazyFunction(dict)
    flagged = False
    motion_npz = factory.LazyAttribute(
        lambda o: _fragment_npz(o.fragment_i)
    )


def _fragment_npz(fragment: Fragment) -> bytes:
    from app.services.skeletons import motion_from_npz

    session = BlendFactory._meta.sqlalchemy_session
    take = session.get(Take, fragment.take_id)
    motion = motion_from_npz(take.motion_npz).slice(fragment.start, fragment.end)
    return motion_to_npz(motion)


class LabelFactory(_Base):
    """An expert label on a fragment (pass ``blend=`` for a blend)."""

    class Meta:
        model = Label
        exclude = ("annotator", "fragment", "blend")

    annotator = factory.SubFactory(UserFactory)
    annotator_id = factory.LazyAttribute(lambda o: o.annotator.id if o.annotator else None)
    fragment = factory.LazyAttribute(lambda o: None if o.blend else FragmentFactory())
    blend = None
    fragment_id = factory.LazyAttribute(lambda o: o.fragment.id if o.fragment else None)
    blend_id = factory.LazyAttribute(lambda o: o.blend.id if o.blend else None)
    item_key = factory.LazyAttribute(
        lambda o: item_key("blend", o.blend.id) if o.blend else item_key("fragment", o.fragment.id)
    )
    flow = 0.0
    weight = 0.0
    time = 0.0
    source = "expert"
    is_repeat = False
