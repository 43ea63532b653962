"""ESDF: exact signed distance at voxel centres, trilinear gradient, out-of-map behaviour."""
from __future__ import annotations

import numpy as np
import pytest
from reference.planner import trilinear_reference
from seal_planner.core.esdf import Esdf, trilinear_distance_gradient

RES = 0.1


def centres(e: Esdf) -> np.ndarray:
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in e.shape], indexing="ij"), -1).reshape(-1, 3)
    return e.voxel_centers(idx)


def box_sdf(q, lo, hi):
    """Exact signed distance of points q (K, 3) to the axis-aligned box [lo, hi]."""
    outside = np.linalg.norm(np.maximum(np.maximum(lo - q, q - hi), 0.0), axis=1)
    inside = np.min(np.minimum(q - lo, hi - q), axis=1)
    return np.where(outside > 0, outside, -inside)


def wall_distance(e: Esdf, q):
    """Distance from points inside the map box to its faces (outside the map is occupied)."""
    return np.min(np.minimum(q - e.bounds_min, e.bounds_max - q), axis=1)


def test_single_box_is_exact_inside_and_outside():
    occ = np.zeros((40, 30, 20), bool)
    occ[10:20, 5:15, 2:8] = True  # world box [1, 2] x [0.5, 1.5] x [0.2, 0.8]
    e = Esdf.from_occupancy(occ, [RES / 2] * 3, RES, ground_z=None)
    q = centres(e)
    expected = np.minimum(box_sdf(q, np.array([1.0, 0.5, 0.2]), np.array([2.0, 1.5, 0.8])), wall_distance(e, q))
    np.testing.assert_allclose(e.grid.reshape(-1), expected, atol=1e-12)
    assert e.grid.flags.c_contiguous and e.grid.dtype == np.float64
    np.testing.assert_allclose(e.bounds_min, [0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(e.bounds_max, [4.0, 3.0, 2.0], atol=1e-12)


def test_sphere_matches_analytic_within_voxelisation():
    n = 50
    c0 = np.array([2.5, 2.5, 2.5])
    R = 1.0
    e0 = Esdf.from_occupancy(np.zeros((n, n, n), bool), [RES / 2] * 3, RES, ground_z=None)
    q = centres(e0)
    occ = (np.linalg.norm(q - c0, axis=1) <= R).reshape(n, n, n)
    e = Esdf.from_occupancy(occ, [RES / 2] * 3, RES, ground_z=None)
    analytic = np.linalg.norm(q - c0, axis=1) - R
    near_sphere = analytic < wall_distance(e, q) - 2 * RES  # where the map walls are not the nearest obstacle
    err = np.abs(e.grid.reshape(-1) - analytic)[near_sphere]
    # voxel centres inside the sphere are occupied: the voxelised surface is within one voxel
    assert err.max() <= RES * np.sqrt(3) / 2 + 1e-12
    assert np.mean(err) < 0.5 * RES
    assert np.all(np.sign(e.grid.reshape(-1)[near_sphere]) == np.where(occ.reshape(-1), -1, 1)[near_sphere])


def test_union_of_random_boxes_is_a_tight_upper_bound():
    rng = np.random.default_rng(7)
    n = np.array([30, 25, 20])
    for _ in range(10):
        occ = np.zeros(n, bool)
        boxes = []
        for _ in range(rng.integers(1, 5)):
            lo = rng.integers(0, n - 3)
            hi = np.minimum(lo + rng.integers(1, 8, 3), n)
            occ[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = True
            boxes.append((lo * RES, hi * RES))
        e = Esdf.from_occupancy(occ, [RES / 2] * 3, RES, ground_z=None)
        q = centres(e)
        free = ~occ.reshape(-1)
        exact = np.min([np.linalg.norm(np.maximum(np.maximum(lo - q, q - hi), 0), axis=1) for lo, hi in boxes]
                       + [wall_distance(e, q)], axis=0)
        got = e.grid.reshape(-1)
        assert np.all(got[free] >= exact[free] - 1e-12)  # never closer than the truth says ...
        assert np.all(got[free] <= exact[free] + (np.sqrt(3) - 1) / 2 * RES + 1e-12)  # ... and never much farther
        assert np.all(got[~free] < 0)


def random_forest_esdf(seed=0, shape=(60, 40, 25)):
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < 0.02
    occ[20:25, 10:30, :] = True
    return Esdf.from_occupancy(occ, [-1.0, 2.0, 0.05], RES)


def test_gradient_matches_central_differences_away_from_voxel_faces():
    e = random_forest_esdf()
    rng = np.random.default_rng(3)
    cells = rng.integers(0, e.shape - 1, (400, 3))
    frac = rng.uniform(0.1, 0.9, (400, 3))  # stay off the planes through voxel centres
    p = e.origin + RES * (cells + frac)
    d, g = e.distance_and_gradient(p)
    h = 1e-6
    fd = np.stack([(e.distance(p + h * ax) - e.distance(p - h * ax)) / (2 * h) for ax in np.eye(3)], axis=1)
    scale = np.maximum(np.linalg.norm(fd, axis=1), 1e-2)
    rel = np.linalg.norm(g - fd, axis=1) / scale
    assert rel.max() < 1e-5
    np.testing.assert_allclose(d, e.distance(p))


def test_compiled_kernel_matches_numpy_reference_inside_and_outside():
    e = random_forest_esdf(1)
    rng = np.random.default_rng(4)
    p = rng.uniform(e.bounds_min - 1.5, e.bounds_max + 1.5, (2000, 3))
    d, g = e.distance_and_gradient(p)
    dr, gr = trilinear_reference(e.grid, e.origin, e.resolution, p)
    np.testing.assert_allclose(d, dr, atol=1e-12)
    np.testing.assert_allclose(g, gr, atol=1e-12)
    d0, gx, gy, gz = trilinear_distance_gradient(e.grid, e.origin, e.resolution, *p[17])
    assert d0 == pytest.approx(d[17], abs=1e-14) and np.allclose([gx, gy, gz], g[17], atol=1e-14)
    # at voxel centres the interpolant reproduces the grid
    idx = rng.integers(0, e.shape, (100, 3))
    np.testing.assert_allclose(e.distance(e.voxel_centers(idx)), e.grid[idx[:, 0], idx[:, 1], idx[:, 2]], atol=1e-12)


def test_outside_the_map_is_occupied_and_pushes_back_in():
    occ = np.zeros((30, 20, 10), bool)
    e = Esdf.from_occupancy(occ, [RES / 2] * 3, RES, ground_z=None)
    mid = (e.bounds_min + e.bounds_max) / 2
    # zero on every face of the map box, negative outside, positive inside
    for axis in range(3):
        for side, face in ((-1, e.bounds_min[axis]), (1, e.bounds_max[axis])):
            p = mid.copy()
            p[axis] = face
            assert e.distance(p)[0] == pytest.approx(0.0, abs=1e-12)
            out = mid.copy()
            out[axis] = face + side * 0.7
            d, g = e.distance_and_gradient(out)
            assert d[0] == pytest.approx(-0.7, abs=1e-12)
            assert g[0, axis] == pytest.approx(-side, abs=1e-12)  # gradient points back into the map
            assert not e.is_inside_map(out)[0] and e.is_inside_map(p)[0]
    # continuous across the border of the box of voxel centres, and far away
    far = np.array([[100.0, 100.0, 100.0]])
    assert e.distance(far)[0] < -100
    t = np.linspace(-0.3, 0.3, 601)
    line = np.stack([np.full_like(t, 1.0), np.full_like(t, 1.0), e.origin[2] + t], 1)
    assert np.max(np.abs(np.diff(e.distance(line)))) < 1.01 * (t[1] - t[0])


def test_ground_is_an_obstacle_and_from_points_matches_from_occupancy():
    # a map box reaching 1 m below the ground: the ground is solid anyway
    pts = np.array([[1.05, 1.05, 1.05], [2.0, 1.0, 0.5], [99.0, 0.0, 0.0], [np.nan, 0, 0]])
    e = Esdf.from_points(pts, [0.0, 0.0, -1.0], [3.0, 2.0, 2.0], RES)
    assert tuple(e.shape) == (30, 20, 30)
    assert e.distance([[0.5, 1.5, -0.5]])[0] < 0  # below ground
    assert e.distance([[0.5, 1.5, 0.3]])[0] == pytest.approx(0.3, abs=1e-9)  # height above ground
    occ = np.zeros((30, 20, 30), bool)
    occ[10, 10, 20] = True
    occ[20, 10, 15] = True
    e2 = Esdf.from_occupancy(occ, [0.05, 0.05, -0.95], RES)
    np.testing.assert_allclose(e.grid, e2.grid)
    # no ground: the floor of the map box is still the map boundary
    e3 = Esdf.from_points(pts, [0.0, 0.0, -1.0], [3.0, 2.0, 2.0], RES, ground_z=None)
    assert e3.distance([[0.45, 1.45, -0.45]])[0] == pytest.approx(0.45, abs=1e-9)


def test_bad_input_is_rejected_with_clear_errors():
    e = random_forest_esdf()
    with pytest.raises(ValueError, match="finite"):
        e.distance([[0.0, np.nan, 0.0]])
    with pytest.raises(ValueError, match="shape"):
        e.distance_and_gradient(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="resolution"):
        Esdf.from_occupancy(np.zeros((3, 3, 3), bool), [0, 0, 0], 0.0)
    with pytest.raises(ValueError, match="bounds_max"):
        Esdf.from_points(np.zeros((0, 3)), [0, 0, 0], [1, 0, 1], 0.1)
    with pytest.raises(ValueError, match="3-D"):
        Esdf.from_occupancy(np.zeros((3, 3), bool), [0, 0, 0], 0.1)
    assert np.all(np.isnan(trilinear_distance_gradient(e.grid, e.origin, e.resolution, np.nan, 0.0, 0.0)))
    assert np.all(np.isnan(trilinear_distance_gradient(e.grid, e.origin, e.resolution, 0.0, np.inf, 0.0)))
    assert not e.is_inside_map([[np.nan, 0.0, 0.0]])[0]
    # a completely occupied map: finite and negative everywhere
    full = Esdf.from_occupancy(np.ones((4, 4, 4), bool), [0, 0, 0], 0.1)
    assert np.all(np.isfinite(full.grid)) and np.all(full.grid < 0)


def test_from_points_does_not_lose_a_voxel_to_rounding():
    """A point exactly on a voxel face ((2.1 + 6) / 0.1 = 80.999...) goes to the voxel above the face."""
    esdf = Esdf.from_points(np.array([[1.05, 2.1, 1.05]]), [0.0, -6.0, 0.0], [3.0, 6.0, 3.0], 0.1, ground_z=None)
    occ = esdf.occupancy
    assert occ.sum() == 1 and occ[10, 81, 10]
