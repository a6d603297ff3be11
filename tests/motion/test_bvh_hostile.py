"""The hostile-BVH set through the parser: only BVHError, bounded time and memory.

More than 10,000 generated files (``tests/hostile_bvh.py``): structural attacks, which must
all be refused, and random mutations of small valid files, which either parse to a finite
motion or are refused. Any other exception, a parse over ``MAX_PARSE_S`` or a peak of
traced memory over ``MAX_PEAK_BYTES`` fails the test, naming the case.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from app.motion import bvh
from app.motion.errors import MotionError
from tests.hostile_bvh import (
    PARSE_LIMITS,
    VALID,
    Case,
    deep_nesting,
    mutation_cases,
    sibling_bomb,
    structural_cases,
)

MAX_PARSE_S = 2.0
MAX_PEAK_BYTES = 512 * 2**20
N_MUTATIONS = 10_000


def _run(case: Case) -> tuple[str, float, int]:
    """``(outcome, seconds, peak traced bytes)``; outcome is ``parsed`` or ``refused``."""
    tracemalloc.reset_peak()
    before = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    try:
        motion = bvh.parse(case.text, **PARSE_LIMITS)
    except MotionError:
        outcome = "refused"
    except Exception as exc:  # noqa: BLE001 - the failure this test looks for
        pytest.fail(f"{case.name}: {type(exc).__name__}: {str(exc)[:200]}")
    else:
        outcome = "parsed"
        assert np.isfinite(motion.rotations).all(), case.name
        assert np.isfinite(motion.translations).all(), case.name
        assert np.isfinite(motion.fps), case.name
        lo, hi = PARSE_LIMITS["fps_range"]
        assert lo <= motion.fps <= hi, case.name
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] - before
    return outcome, seconds, peak


@pytest.fixture
def traced():
    bvh.parse(VALID)  # compile the numba kernels outside the timed parses
    tracemalloc.start()
    try:
        yield
    finally:
        tracemalloc.stop()


@pytest.mark.slow
def test_hostile_set_raises_only_bvherror_fast_and_small(traced):
    cases = structural_cases() + mutation_cases(N_MUTATIONS, seed=16)
    assert len(cases) >= 10_000
    outcomes = {"parsed": 0, "refused": 0}
    slowest, biggest = (0.0, ""), (0, "")
    for case in cases:
        outcome, seconds, peak = _run(case)
        if case.must_fail:
            assert outcome == "refused", f"{case.name} was accepted"
        outcomes[outcome] += 1
        slowest = max(slowest, (seconds, case.name))
        biggest = max(biggest, (peak, case.name))
    print(f"\n{len(cases)} cases: {outcomes}; slowest {slowest[0]:.3f} s ({slowest[1]}); "
          f"largest peak {biggest[0] / 2**20:.1f} MiB ({biggest[1]})")
    assert slowest[0] < MAX_PARSE_S, slowest
    assert biggest[0] < MAX_PEAK_BYTES, biggest
    assert outcomes["parsed"] > 100 and outcomes["refused"] > 5_000  # the set is varied


def test_sibling_bomb_is_refused_before_allocating(traced):
    """The issue's 909 KB file: (10000, 30001, 3) arrays if it were accepted."""
    text = sibling_bomb(30_000, 10_000)
    assert len(text) < 1_000_000
    outcome, seconds, peak = _run(Case("bomb", text, True))
    assert outcome == "refused"
    assert peak < 50 * 2**20, peak
    with pytest.raises(MotionError, match=r"more than 500 joints"):
        bvh.parse(text)  # the core's own default limit
    smaller = sibling_bomb(2_000, 1_000)  # under the old parser: accepted and stored
    with pytest.raises(MotionError, match=r"more than 500 joints"):
        bvh.parse(smaller)
    frames = sibling_bomb(400, 5_000)  # few joints, many frames: frames x joints limit
    with pytest.raises(MotionError, match=r"line 408: 5000 frames x 401 joints is 2005000"):
        bvh.parse(frames)
    # within the limits the same shapes parse
    assert bvh.parse(sibling_bomb(400, 4_000)).rotations.shape == (4_000, 401, 3)
    assert bvh.parse(frames, max_frame_joints=None).n_frames == 5_000


def test_deep_nesting_is_refused_without_tokenising_everything():
    text = deep_nesting(50_000)
    with pytest.raises(MotionError, match=r"line 4002: hierarchy nested deeper than 1000"):
        bvh.parse(text, max_joints=None)
    t0 = time.process_time()
    with pytest.raises(MotionError, match=r"line 2002: more than 500 joints"):
        bvh.parse(text)
    # refusing splits about 2,000 of the 200,000 hierarchy lines into tokens; a coarse
    # guard on CPU time (tokenising the whole hierarchy first took 0.8 s, this ~0.1 s)
    assert time.process_time() - t0 < 0.5


def test_joint_limit_is_a_parameter():
    text = sibling_bomb(10, 2)
    assert bvh.parse(text, max_joints=11).n_joints == 11
    with pytest.raises(MotionError, match=r"line 15: more than 10 joints \(the limit\)"):
        bvh.parse(text, max_joints=10)
