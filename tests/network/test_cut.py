"""Inclusion cut rules on hand-built networks (unit disk at the origin, D = 2)."""
import numpy as np
import pytest

from fenics_fiber.network.cut import cut_inclusion
from fenics_fiber.network.graph import Network, NetworkError


def net(nodes, segments):
    return Network(np.array(nodes, float), np.array(segments), domain_size=10.0)


def test_inside_deleted_crossing_cut_and_attached():
    # 0-1 wholly inside; 1-2 crosses the circle; 2-3 outside, joined to the cut segment
    n = net([[-0.5, 0], [0.5, 0], [2, 0], [3, 0]], [[0, 1], [1, 2], [2, 3]])
    out = cut_inclusion(n, 2.0, 0.05)
    assert out.report["removed_inside_segments"] == 1 and out.report["cut_segments"] == 1
    assert len(out.segments) == 2 and len(out.attachment) == 1
    p = out.nodes[out.attachment[0]]
    assert np.hypot(*p) == pytest.approx(1.0, abs=1e-14) and p[0] == pytest.approx(1.0)


def test_chord_through_disk_kept_and_not_attached():
    # 0-1 passes through the disk with both ends outside; 2-3 crosses the circle (attachment)
    n = net([[-2, 0.1], [2, 0.1], [0, 0.5], [0, 3]], [[0, 1], [2, 3], [1, 3]])
    out = cut_inclusion(n, 2.0, 0.05)
    assert out.report["passing_segments"] == 1
    a = out.nodes[out.attachment]
    assert len(a) == 1 and a[0] == pytest.approx([0, 1.0])
    lengths = sorted(out.lengths())
    assert lengths[-1] == pytest.approx(4.0)                  # the passing segment, intact


def test_outside_end_near_circle_is_snapped_not_stubbed():
    n = net([[0, 0], [1.02, 0], [3, 0]], [[0, 1], [1, 2]])
    out = cut_inclusion(n, 2.0, 0.05)
    assert out.report["snapped_attachment_nodes"] == 1
    assert out.nodes[out.attachment[0]] == pytest.approx([1.0, 0.0])
    assert out.lengths().min() >= 0.05


def test_an_end_near_the_circle_with_several_segments_inside_is_snapped_once():
    # found by the fuzzing: node 2 is the outside end of two segments into the disk; it was
    # scaled once per segment, ending inside the circle (0.95 / 1.05 of the radius)
    n = net([[0.3, 0.2], [0.3, -0.2], [1.05, 0], [3, 0]], [[0, 2], [1, 2], [2, 3]])
    out = cut_inclusion(n, 2.0, 0.1)
    assert out.report["snapped_attachment_nodes"] == 1 and len(out.attachment) == 1
    assert np.hypot(*out.nodes[out.attachment[0]]) == pytest.approx(1.0, abs=1e-15)


def test_cut_points_closer_than_min_segment_merge():
    n = net([[0, 0], [3, 0.0], [3, 0.05]], [[0, 1], [0, 2]])
    out = cut_inclusion(n, 2.0, 0.05)
    assert len(out.attachment) == 1 and len(out.segments) == 2


def test_clusters_without_attachment_are_dropped():
    n = net([[0, 0], [2, 0], [5, 5], [6, 5], [6, 6]], [[0, 1], [2, 3], [3, 4]])
    out = cut_inclusion(n, 2.0, 0.05)
    assert out.report["dropped_clusters"] == 1 and out.report["dropped_cluster_segments"] == 2
    assert len(out.segments) == 1


def test_no_attachment_is_an_error_naming_the_key():
    n = net([[2, 0], [3, 0]], [[0, 1]])
    with pytest.raises(NetworkError) as err:
        cut_inclusion(n, 2.0, 0.05)
    assert err.value.key == "inclusion.diameter"


def test_two_inclusions_a_fiber_between_them_joins_their_circles():
    # disks at (-2, 0) and (2, 0): 0-1 runs from inside one into the other; 2-3 crosses the
    # first circle only; 4-5 is outside both and attached to neither (dropped)
    n = net([[-2, 0.2], [2, 0.2], [-2, -0.5], [-2, -3], [4, 4], [4, 3]],
            [[0, 1], [2, 3], [4, 5]])
    out = cut_inclusion(n, 2.0, 0.05, centers=((-2.0, 0.0), (2.0, 0.0)))
    assert out.centers == ((-2.0, 0.0), (2.0, 0.0)) and out.center == (-2.0, 0.0)
    assert out.report["cut_segments"] == 3 and out.report["dropped_clusters"] == 1
    assert len(out.segments) == 2 and len(out.attachment) == 3
    owner = out.attachment_owner()
    assert sorted(owner.tolist()) == [0, 0, 1]
    bridge = [s for s in out.segments if set(s) <= set(out.attachment.tolist())]
    assert len(bridge) == 1                  # the fiber between the two circles
    ends = out.nodes[bridge[0]]
    r = np.hypot(*(ends[:, None] - np.array([[-2, 0], [2, 0]])[None]).transpose(2, 0, 1))
    assert np.sort(np.abs(r - 1.0).min(axis=1)) == pytest.approx([0, 0], abs=1e-14)


def test_inclusions_of_two_diameters():
    # disks of radius 1 at (-2, 0) and 0.5 at (2, 0); the fiber between them is cut at each
    n = net([[-2, 0.2], [2, 0.2], [2, -0.3], [2, -3]], [[0, 1], [2, 3]])
    out = cut_inclusion(n, 2.0, 0.05, centers=((-2.0, 0.0), (2.0, 0.0)), diameters=(2.0, 1.0))
    assert out.radii == (1.0, 0.5) and out.radius == 1.0
    r = np.hypot(*(out.nodes[out.attachment] - np.array([[2.0, 0.0]])).T)
    assert sorted(np.round(r, 12).tolist())[:2] == [0.5, 0.5]
    assert sorted(out.attachment_owner().tolist()) == [0, 1, 1]


def test_each_of_several_inclusions_needs_attachment_points():
    n = net([[-2, 0], [-4, 0]], [[0, 1]])
    with pytest.raises(NetworkError, match=r"at \[2.0, 0.0\] has no attachment"):
        cut_inclusion(n, 2.0, 0.05, centers=((-2.0, 0.0), (2.0, 0.0)))
