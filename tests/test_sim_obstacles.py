"""seal_sim obstacles: exact distances, collision cases (grazing, inside, moving cylinder), generator, occupancy."""
from __future__ import annotations

import math

import numpy as np
import pytest
from seal_msgs_py.types import Command, State
from seal_sim.core import obstacles as O
from seal_sim.core import plant as P


def _arrays(boxes=(), cyls=(), moving=()):
    return O.pack([O.BoxSpec(**b) for b in boxes], [O.CylinderSpec(**c) for c in cyls],
                  [O.MovingCylinderSpec(**m) for m in moving])


ARR = _arrays(boxes=[{"min": [1, 1, 0], "max": [2, 3, 2]}], cyls=[{"center": [-2, 0], "radius": 0.5, "z_min": 0, "z_max": 3}],
              moving=[{"waypoints": [[0, -3], [0, 3], [2, 3]], "speed": 1.0, "radius": 0.3}])


def test_compiled_distances_match_reference():
    rng = np.random.default_rng(1)
    tmp = np.zeros(4)
    for p in rng.uniform(-4, 4, size=(400, 3)):
        t = rng.uniform(0, 20)
        d, kind, idx = P.clearance(p[0], p[1], p[2], t, ARR.boxes, ARR.cylinders, ARR.moving, ARR.waypoints, tmp)
        dr, kr, ir = O.signed_distance(p, ARR, t)
        assert d == pytest.approx(dr, abs=1e-12)
        assert (P.KIND_NAMES[kind], idx) == (kr, ir)


def test_signed_distance_hand_cases():
    box = _arrays(boxes=[{"min": [0, 0, 0], "max": [2, 2, 2]}])
    assert O.signed_distance([3, 1, 1], box)[0] == pytest.approx(1.0)
    assert O.signed_distance([3, 3, 1], box)[0] == pytest.approx(math.sqrt(2))
    assert O.signed_distance([1, 1, 1], box)[0] == pytest.approx(-1.0)
    assert O.signed_distance([1.8, 1, 1], box)[0] == pytest.approx(-0.2)
    cyl = _arrays(cyls=[{"center": [0, 0], "radius": 1.0, "z_min": 0, "z_max": 2}])
    assert O.signed_distance([2, 0, 1], cyl)[0] == pytest.approx(1.0)
    assert O.signed_distance([0, 0, 3], cyl)[0] == pytest.approx(1.0)
    assert O.signed_distance([2, 0, 3], cyl)[0] == pytest.approx(math.sqrt(2))
    assert O.signed_distance([0.5, 0, 1], cyl)[0] == pytest.approx(-0.5)


def test_moving_cylinder_ping_pong():
    st = O.moving_state(ARR, 0.0)
    np.testing.assert_allclose(st[0], [0, -3, 0, 1])
    np.testing.assert_allclose(O.moving_state(ARR, 7.0)[0], [1, 3, 1, 0])  # on the second segment
    np.testing.assert_allclose(O.moving_state(ARR, 9.0)[0], [1, 3, -1, 0])  # turned at the end (L = 8) and back
    np.testing.assert_allclose(O.moving_state(ARR, 16.0 + 3.0)[0], [0, 0, 0, 1])  # period 2L / v = 16 s
    ob = O.moving_obstacles(ARR, 3.0)[0]
    assert ob.id == 1000 and ob.radius == 0.3 and ob.height == pytest.approx(2.5)
    np.testing.assert_allclose(ob.position, [0, 0, 1.25])
    np.testing.assert_allclose(ob.velocity, [0, 1, 0])


def _constant_velocity_plant():
    pp = P.load_plant_params(overrides={"quad_drag": 0.0, "vehicle.drag": [0.0, 0.0, 0.0]})
    return pp, P.Plant(pp)


def _fly(arr, p0, v0, seconds, dt=0.01):
    """Fly at constant velocity (no drag, hover thrust) and return the first collision result."""
    pp, pl = _constant_velocity_plant()
    pl.reset(State(p=p0, v=v0))
    geo = arr.packed()
    hover = Command(thrust=pp.vehicle.hover_thrust)
    for _ in range(int(round(seconds / dt))):
        res = pl.step_checked(hover, np.zeros(3), dt, geo).copy()
        if res[P.R_HIT_KIND] > 0:
            return res, pl
    return None, pl


def test_collision_time_against_a_box_face():
    arr = _arrays(boxes=[{"min": [2, -1, 0], "max": [3, 1, 3]}])
    res, _ = _fly(arr, [0, 0, 1], [1, 0, 0], 3.0)
    assert res is not None and res[P.R_HIT_KIND] == P.KIND_BOX and res[P.R_HIT_INDEX] == 0
    # centre reaches 2 - 0.25 at t = 1.75 s; detected at the first 2 ms substep after
    assert 1.75 <= res[P.R_HIT_T] <= 1.75 + 0.002 + 1e-9
    assert res[P.R_HIT_DIST] < 0.25


@pytest.mark.parametrize("offset, hit", [(0.25 + 0.005, False), (0.25 - 0.005, True)])
def test_grazing_a_box_edge(offset, hit):
    arr = _arrays(boxes=[{"min": [2, -1, 0], "max": [3, 1, 3]}])
    res, _ = _fly(arr, [0, 1 + offset, 1], [1, 0, 0], 5.0)
    assert (res is not None) == hit


def test_inside_an_obstacle_collides_immediately():
    arr = _arrays(cyls=[{"center": [0, 0], "radius": 1.0, "z_min": 0, "z_max": 3}])
    res, _ = _fly(arr, [0.2, 0, 1], [0, 0, 0], 0.05)
    assert res is not None and res[P.R_HIT_KIND] == P.KIND_CYLINDER
    assert res[P.R_HIT_T] == pytest.approx(0.002) and res[P.R_HIT_DIST] < 0


def test_moving_cylinder_hits_hovering_vehicle_at_known_time():
    arr = _arrays(moving=[{"waypoints": [[5, -3], [5, 3]], "speed": 1.0, "radius": 0.3, "z_min": 0, "z_max": 2.5}])
    res, _ = _fly(arr, [5, 0, 1], [0, 0, 0], 5.0)
    assert res is not None and res[P.R_HIT_KIND] == P.KIND_MOVING
    t_hit = 3.0 - (0.3 + 0.25)  # axis at y = -3 + t reaches r + radius
    assert t_hit <= res[P.R_HIT_T] <= t_hit + 0.002 + 1e-9
    # above the column top it passes underneath
    res2, _ = _fly(arr, [5, 0, 2.5 + 0.26], [0, 0, 0], 5.0)
    assert res2 is None


def test_generator_is_seeded_and_respects_gaps():
    spec = O.RandomObstacles(seed=3, region_min=[0, 0], region_max=[20, 10], density=0.08, min_gap=1.0, keep_clear=2.0)
    keep = [[1.0, 5.0, 1.5], [19.0, 5.0, 1.5]]
    b1, c1 = O.generate_obstacles(spec, keep)
    b2, c2 = O.generate_obstacles(spec, keep)
    assert [b.min for b in b1] == [b.min for b in b2] and [c.center for c in c1] == [c.center for c in c2]
    assert len(b1) + len(c1) == 16 and len(b1) > 0 and len(c1) > 0
    b3, c3 = O.generate_obstacles(O.RandomObstacles(**{**spec.__dict__, "seed": 4}), keep)
    assert [c.center for c in c3] != [c.center for c in c1]
    arr = O.pack(b1, c1, [])
    for p in keep:
        assert O.signed_distance(p, arr)[0] > 2.0 - 1e-9
    circles = [(np.mean([b.min[:2], b.max[:2]], axis=0), 0.5 * math.hypot(b.max[0] - b.min[0], b.max[1] - b.min[1])) for b in b1]
    circles += [(np.asarray(c.center), c.radius) for c in c1]
    for i in range(len(circles)):
        for j in range(i):
            (ci, ri), (cj, rj) = circles[i], circles[j]
            assert np.linalg.norm(ci - cj) >= ri + rj + 1.0 - 1e-9
    # an overfull region stops at what fits instead of looping
    full = O.RandomObstacles(seed=0, region_min=[0, 0], region_max=[3, 3], density=10.0, max_tries=500)
    bf, cf = O.generate_obstacles(full)
    assert 0 < len(bf) + len(cf) < 90


def test_occupancy_is_conservative_and_tight():
    arr = _arrays(boxes=[{"min": [1.0, 1.0, 0.0], "max": [2.0, 1.5, 1.0]}],
                  cyls=[{"center": [5.0, 5.0], "radius": 0.7, "z_min": 0.0, "z_max": 2.0}])
    res = 0.25
    occ, origin = O.occupancy(arr, [0, 0, 0], [8, 8, 3], res)
    assert occ.shape == (32, 32, 12) and occ.dtype == bool
    np.testing.assert_array_equal(origin, [0, 0, 0])
    centres = O.voxel_centres(occ, origin, res)
    # every voxel whose centre lies in an obstacle is occupied ...
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in occ.shape], indexing="ij"), -1).reshape(-1, 3)
    allc = origin + (idx + 0.5) * res
    inside = np.array([O.signed_distance(c, arr)[0] <= 0 for c in allc])
    assert np.all(occ.reshape(-1)[inside])
    # ... and no occupied voxel is farther from an obstacle than half its diagonal
    d = np.array([O.signed_distance(c, arr)[0] for c in centres])
    assert np.all(d <= res * math.sqrt(3) / 2 + 1e-9)
    assert occ[4:8, 4:6, 0:4].all() and occ[4:8, 4:6, 4:].sum() == 0  # the box exactly on voxel faces
    with pytest.raises(ValueError, match="resolution"):
        O.occupancy(arr, [0, 0, 0], [8, 8, 3], 0.0)


def test_occupancy_keeps_a_slot_whose_faces_round_badly():
    """(2.1 + 6) / 0.1 = 80.999...: the face at y = 2.1 must not take the voxel below it."""
    arr = _arrays(boxes=[{"min": [4.0, -6.0, 0.0], "max": [5.0, 0.9, 4.0]}, {"min": [4.0, 2.1, 0.0], "max": [5.0, 6.0, 4.0]}],
                  cyls=[{"center": [10.0, 0.3], "radius": 0.3, "z_min": 0.0, "z_max": 4.0}])
    res = 0.1
    occ, origin = O.occupancy(arr, [0.0, -6.0, 0.0], [12.0, 6.0, 4.0], res)
    ys = origin[1] + (np.arange(occ.shape[1]) + 0.5) * res
    column = occ[45, :, 10]  # x = 4.55 m, through both boxes
    free = ys[~column]
    assert free.min() == pytest.approx(0.95) and free.max() == pytest.approx(2.05)  # the slot keeps 1.2 m (12 voxels)
    assert (~column).sum() == 12
    # a cylinder of radius 0.3 centred on a voxel boundary covers exactly 6 voxels across (not 8)
    assert occ[100 - 3:100 + 3, 63, 10].all() and not occ[96, 63, 10] and not occ[103, 63, 10]


def test_specs_validate():
    with pytest.raises(ValueError, match="min"):
        O.BoxSpec(min=[0, 0, 0], max=[1, -1, 1])
    with pytest.raises(ValueError, match="waypoints"):
        O.MovingCylinderSpec(waypoints=[[0, 0]], speed=1.0, radius=0.3)
    with pytest.raises(ValueError, match="z_min"):
        O.CylinderSpec(center=[0, 0], radius=0.2, z_min=2.0, z_max=1.0)
