"""Formation geometry against hand-computed offsets (issue 18, mutation shard of ``flatsim/formations.py``).

Every expected value below is worked out by hand from the shape's definition (line abreast,
single file, a V at 45 degrees, a circle with chords ``spacing``, a square grid) and the eq 27
convention: a follower sits at ``p_parent - l [cos(phi + theta), sin(phi + theta)]``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flatsim import formations as fm

A = 1 / math.sqrt(2)


@pytest.mark.parametrize(("shape", "n", "spacing", "expected"), [
    ("line", 3, 0.5, [[0, 0.5], [0, -0.5], [0, 1.0]]),                     # left, right, left again
    ("column", 2, 0.3, [[-0.3, 0], [-0.6, 0]]),
    ("wedge", 3, 1.0, [[-A, A], [-A, -A], [-2 * A, 2 * A]]),               # arms at 45 degrees
    ("wedge", 2, 0.5, [[-A / 2, A / 2], [-A / 2, -A / 2]]),
    ("circle", 1, 0.7, [[-0.7, 0]]),                                       # right behind
    ("circle", 2, 0.7, [[-0.7, 0], [0.7, 0]]),                             # chord 1.4 > spacing
    ("circle", 4, 1.0, [[-1, 0], [0, -1], [1, 0], [0, 1]]),                # radius max(1, 1/sqrt 2) = 1
    ("grid", 1, 0.5, [[0, 0.5]]),                                          # 2 columns, leader at (0, 0)
    ("grid", 3, 1.0, [[0, 1], [-1, 0], [-1, 1]]),
    ("grid", 4, 1.0, [[0, -1], [0, 1], [-1, -1], [-1, 0]]),                # 3 columns, leader in the middle
    ("grid", 8, 0.5, [[0, -0.5], [0, 0.5], [-0.5, -0.5], [-0.5, 0], [-0.5, 0.5], [-1, -0.5], [-1, 0], [-1, 0.5]]),
])
def test_shape_offsets_by_hand(shape, n, spacing, expected):
    np.testing.assert_allclose(fm.shape_offsets(shape, n, spacing), expected, atol=1e-15)


@pytest.mark.parametrize("n", [6, 8, 13])
def test_circle_radius_makes_neighbouring_chords_equal_the_spacing(n):
    off = fm.shape_offsets("circle", n, 0.4)
    radius = 0.4 / (2 * math.sin(math.pi / n))  # chord 2 R sin(pi / n) = spacing (R >= spacing for n >= 6)
    np.testing.assert_allclose(np.hypot(off[:, 0], off[:, 1]), radius, rtol=1e-14)
    chords = np.linalg.norm(off - np.roll(off, 1, axis=0), axis=1)
    np.testing.assert_allclose(chords, 0.4, rtol=1e-12)
    np.testing.assert_allclose(off[0], [-radius, 0], atol=1e-15)


@pytest.mark.parametrize(("args", "message"), [
    (("line", 0, 1.0), "n_followers: must be >= 1, got 0"),
    (("line", 2, 0.0), "spacing: must be a finite number > 0, got 0.0"),
    (("line", 2, -1.0), "spacing: must be a finite number > 0, got -1.0"),
    (("line", 2, math.inf), "spacing: must be a finite number > 0, got inf"),
    (("line", 2, math.nan), "spacing: must be a finite number > 0, got nan"),
    (("ring", 2, 1.0), "shape: unknown shape 'ring' (expected one of ('line', 'column', 'wedge', 'circle', 'grid') "
                       "or an explicit list)"),
])
def test_shape_errors_name_the_field(args, message):
    with pytest.raises(ValueError) as err:
        fm.shape_offsets(*args)
    assert str(err.value) == message


def test_one_follower_is_accepted():
    np.testing.assert_allclose(fm.shape_offsets("column", 1, 2.0), [[-2.0, 0.0]])


@pytest.mark.parametrize(("topology", "expected"), [
    ("leader", [0, 0, 0, 0, 0, 0]),
    ("chain", [0, 1, 2, 3, 4, 5]),
    ("tree", [0, 0, 1, 1, 2, 2]),  # 1, 2 on the leader, 3, 4 on follower 1, 5, 6 on follower 2
])
def test_parents_by_hand(topology, expected):
    assert fm.parents(topology, 6) == expected


def test_unknown_topology_message():
    with pytest.raises(ValueError) as err:
        fm.parents("ring", 3)
    assert str(err.value) == ("topology: unknown topology 'ring' (expected one of ('leader', 'chain', 'tree') "
                              "or a list of parents)")


@pytest.mark.parametrize("par", [[0], [0, 1, 1], [2, 0], [0, 3, 1], [np.int64(0), np.int64(1)]])
def test_valid_parent_lists_pass(par):
    fm.check_parents(par)  # raises on failure; the parent n (the last follower) is a valid index


@pytest.mark.parametrize(("par", "message"), [
    ([2], "topology[0]: parent 2 is not 0 (leader) .. 1"),
    ([0, -1], "topology[1]: parent -1 is not 0 (leader) .. 2"),
    ([0.0], "topology[0]: parent 0.0 is not 0 (leader) .. 1"),
    ([0, 2], "topology[1]: follower2 cannot reference itself"),
    ([2, 1], "topology: cycle through follower1"),
    ([0, 3, 2], "topology: cycle through follower2"),
])
def test_invalid_parent_lists_name_the_entry(par, message):
    with pytest.raises(ValueError) as err:
        fm.check_parents(par)
    assert str(err.value) == message


def test_offsets_to_l_phi_by_hand():
    # behind the leader: l = 1, phi = 0; left of follower 1: l = 1, phi = -pi/2 (p - l (cos phi, sin phi))
    off = np.array([[-1.0, 0.0], [-1.0, 1.0], [0.0, -2.0]])
    got = fm.offsets_to_l_phi(off, [0, 1, 0])
    np.testing.assert_allclose(got, [[1, 0], [1, -math.pi / 2], [2, math.pi / 2]], atol=1e-15)


@pytest.mark.parametrize(("off", "par", "who"), [([[0.0, 0.0]], [0], 1), ([[-1.0, 0.0], [-1.0, 0.0]], [0, 1], 2)])
def test_a_follower_on_its_parent_is_refused(off, par, who):
    with pytest.raises(ValueError) as err:
        fm.offsets_to_l_phi(np.array(off), par)
    assert str(err.value) == f"shape: follower{who} coincides with its parent"


def test_l_phi_to_offsets_resolves_parents_listed_after_their_children():
    # follower 1 references follower 2, which references the leader: 1 m and 0.5 m behind their parent
    np.testing.assert_allclose(fm.l_phi_to_offsets(np.array([[1.0, 0.0], [0.5, 0.0]]), [2, 0]), [[-1.5, 0], [-0.5, 0]])
    # bearing pi/2: p_parent - l (0, 1), i.e. to the right
    np.testing.assert_allclose(fm.l_phi_to_offsets(np.array([[0.5, math.pi / 2]]), [0]), [[0, -0.5]], atol=1e-15)


def test_world_poses_rotate_offsets_by_the_leader_heading():
    # leader at (1, 2) facing +y: behind it is -y, its left is -x
    got = fm.world_poses(np.array([[-1.0, 0.0], [0.0, 1.0]]), [1.0, 2.0, math.pi / 2])
    np.testing.assert_allclose(got, [[1, 1, math.pi / 2], [0, 2, math.pi / 2]], atol=1e-15)
    got = fm.world_poses(np.array([[2.0, 1.0]]), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(got, [[2, 1, 0]])
