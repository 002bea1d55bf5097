"""A push moves the base the way it pushes."""

import numpy as np
import pytest

PUSH_START_S, PUSH_S = 0.2, 0.2
FORCE_N = 8.0


def displacement_after_push(episode, direction) -> np.ndarray:
    """Base xy displacement at the end of a push on a standing robot (μ 0.8), less that of
    the same episode without it (the robot settles by a few mm as it stands)."""
    fx, fy = (FORCE_N * c for c in direction)
    text = (
        f"pushes: [{{start_s: {PUSH_START_S}, duration_s: {PUSH_S}, force_N: [{fx}, {fy}, 0.0]}}]"
    )
    pushed, _ = episode("default", "stand", text, duration_s=0.6)
    still, _ = episode("default", "stand", duration_s=0.6)
    assert not pushed.fell
    end = int(np.searchsorted(pushed.times_s, PUSH_START_S + PUSH_S - 1e-9))
    return (pushed.base_positions[end] - still.base_positions[end])[:2]


@pytest.mark.parametrize("direction", [(0, 1), (0, -1), (1, 0), (-1, 0)])
def test_a_push_moves_the_base_in_its_direction(episode, direction):
    moved = displacement_after_push(episode, direction)
    along = float(np.dot(moved, direction))
    across = float(direction[0] * moved[1] - direction[1] * moved[0])
    assert along > 0.005, moved  # 5 mm or more the way it pushes
    assert abs(across) < 0.5 * along, moved  # more along than across it


def test_pushes_from_the_left_and_right_move_the_base_by_mirror_images(episode):
    # The robot is its own mirror image across its sagittal plane.
    left, right = (displacement_after_push(episode, d) for d in ((0, 1), (0, -1)))
    assert left[1] > 0.005 and right[1] < -0.005
    np.testing.assert_allclose(left, right * np.array([1.0, -1.0]), atol=1e-4)
