"""Planner objective: compiled kernel == numpy reference, central-difference gradients of every
term alone and of the whole cost, continuity in T, penalty geometry."""
import numpy as np
import pytest
from reference.planner import reference_objective
from seal_planner.core import minco
from seal_planner.core import objective as ob
from seal_planner.core.esdf import Esdf

_ESDF = {}


def _esdf(seed):
    if seed not in _ESDF:
        rng = np.random.default_rng(seed)
        occ = np.zeros((70, 45, 26), bool)
        X, Y = np.meshgrid(np.arange(70), np.arange(45), indexing="ij")
        for _ in range(7):
            cx, cy, r = rng.integers(10, 60), rng.integers(5, 40), rng.integers(2, 5)
            occ[(X - cx) ** 2 + (Y - cy) ** 2 < r * r, :] = True
        occ[30:36, 10:20, :12] = True  # a box
        _ESDF[seed] = Esdf.from_occupancy(occ, [0.05, 0.05, 0.05], 0.1, ground_z=None)
    return _ESDF[seed]


def _problem(seed, M=5, time_map="rational", **over):
    """A random problem whose samples hit every penalty (close to trees, the moving obstacle,
    fast and jerky)."""
    rng = np.random.default_rng(seed)
    es = _esdf(seed % 3)
    head = np.array([[0.5, 0.6, 1.2], rng.normal(size=3), rng.normal(size=3)])
    tail = np.array([[6.3, 3.8, 1.4], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    q = np.linspace(head[0], tail[0], M + 1)[1:-1] + rng.normal(scale=0.4, size=(M - 1, 3))
    T = rng.uniform(0.35, 0.9, M)
    obs = np.array([[3.0, 2.0, 1.3, 0.4, -0.3, 0.0, 0.4, 0.8],
                    [2.0, 3.0, 2.6, 0.0, 0.2, 0.0, 0.3, 0.5]])
    kw = dict(head=head, tail=tail, num_pieces=M, delta=0.1, dq=rng.uniform(0.3, 0.7, 25),
              grid=es.grid, origin=es.origin, resolution=es.resolution, obstacles=obs,
              obstacle_tmax=np.array([2.0, 10.0]), d_s=0.3, d_c=0.5, v_max=1.5, a_max=2.0, rho=7.0, w_energy=0.3,
              lambda_s=5.0, lambda_d=3.0, lambda_f=2.0, time_map=time_map)
    if time_map == "bounded":
        kw.update(t_lo=0.2 * T, t_hi=3.0 * T + 0.2)
    kw.update(over)
    pb = ob.ObjectiveProblem(**kw)
    return pb, pb.pack(q, T)


def _fd(fun, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        g[i] = (fun(x + e) - fun(x - e)) / (2 * h)
    return g


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("time_map", ["rational", "bounded"])
def test_kernel_matches_reference(seed, time_map):
    pb, x = _problem(seed, M=3 + seed % 4, time_map=time_map)
    obj = ob.Objective(pb)
    f, g = obj(x)
    fr, gr = reference_objective(x, obj.problem)
    assert np.isfinite(f) and f > 0
    assert abs(f - fr) <= 1e-10 * abs(fr)
    assert _rel(g, gr) < 1e-9
    terms = obj.terms(x)
    assert terms["static"] > 0 and terms["dynamic"] > 0 and terms["velocity"] > 0 and terms["acceleration"] > 0


@pytest.mark.parametrize("seed", range(4))
def test_whole_objective_gradient_central_differences(seed):
    pb, x = _problem(seed)
    obj = ob.Objective(pb)
    g = obj(x)[1]
    assert _rel(g, _fd(lambda xx: obj(xx)[0], x)) < 1e-5


TERMS = {
    "energy": dict(w_energy=1.0, rho=0.0, lambda_s=0.0, lambda_d=0.0, lambda_f=0.0),
    "time": dict(w_energy=0.0, rho=3.0, lambda_s=0.0, lambda_d=0.0, lambda_f=0.0),
    "static": dict(w_energy=0.0, rho=0.0, lambda_s=1.0, lambda_d=0.0, lambda_f=0.0),
    "dynamic": dict(w_energy=0.0, rho=0.0, lambda_s=0.0, lambda_d=1.0, lambda_f=0.0),
    "velocity": dict(w_energy=0.0, rho=0.0, lambda_s=0.0, lambda_d=0.0, lambda_f=1.0, a_max=1e3),
    "acceleration": dict(w_energy=0.0, rho=0.0, lambda_s=0.0, lambda_d=0.0, lambda_f=1.0, v_max=1e3),
}


@pytest.mark.parametrize("term", list(TERMS))
@pytest.mark.parametrize("seed", [10, 11])
def test_each_term_alone_central_differences(term, seed):
    pb, x = _problem(seed, time_map="bounded" if seed % 2 else "rational", **TERMS[term])
    obj = ob.Objective(pb)
    f, g = obj(x)
    assert f > 0, term
    assert _rel(g, _fd(lambda xx: obj(xx)[0], x)) < 1e-5
    fr, gr = reference_objective(x, obj.problem)
    assert abs(f - fr) <= 1e-10 * abs(fr) and _rel(g, gr) < 1e-9


def test_cost_is_continuous_when_the_sample_count_changes():
    """Scaling all durations moves T_sum across multiples of delta; the cost must not jump."""
    pb, x = _problem(3, M=4, dq=np.full(60, 0.5))
    obj = ob.Objective(pb)
    nq = 3 * (pb.num_pieces - 1)
    q, T = pb.unpack(x)
    base = T / T.sum()
    target = 0.1 * np.ceil(T.sum() / 0.1) + 0.1  # a multiple of delta
    vals = []
    for eps in (-1e-7, -1e-9, 1e-9, 1e-7):
        Ts = base * (target + eps)
        xx = np.concatenate([x[:nq], minco.tau_from_time(Ts)])
        vals.append(obj(xx)[0])
    assert abs(vals[1] - vals[2]) < 1e-6 * abs(vals[1])
    assert abs(vals[0] - vals[3]) < 1e-3 * abs(vals[1])


def _single_sample_problem(p, **over):
    """A 1-piece trajectory resting at p: every sample sees the same position."""
    head = np.array([p, np.zeros(3), np.zeros(3)])
    kw = dict(head=head, tail=head.copy(), num_pieces=1, delta=0.1, dq=np.array([0.4]), w_energy=0.0, rho=0.0,
              lambda_s=0.0, lambda_d=1.0, lambda_f=0.0, d_s=0.3, d_c=0.2, v_max=3.0, a_max=4.0)
    kw.update(over)
    pb = ob.ObjectiveProblem(**kw)
    return ob.Objective(pb), pb.pack(np.zeros((0, 3)), [1.0])


def test_dynamic_penalty_geometry_cylinder_and_horizon():
    # cylinder at the origin, radius 0.5, half height 1: threshold = 0.4 + 0.2 + 0.5 = 1.1 m
    cyl = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 1.0]])
    for p, hit in (([1.0, 0.0, 1.5], True), ([1.2, 0.0, 1.5], False), ([0.0, 0.0, 3.05], True),
                   ([0.0, 0.0, 3.2], False), ([1.0, 0.0, 2.5], False)):
        obj, x = _single_sample_problem(p, obstacles=cyl, obstacle_tmax=np.array([10.0]))
        assert (obj.terms(x)["dynamic"] > 0) == hit, p
    # within the height the clearance is horizontal: same penalty at any z inside the obstacle
    vals = []
    for z in (0.2, 1.0, 1.9):
        obj, x = _single_sample_problem([0.8, 0.3, z], obstacles=cyl, obstacle_tmax=np.array([10.0]))
        vals.append(obj.terms(x)["dynamic"])
    assert np.allclose(vals, vals[0]) and vals[0] > 0
    # a moving obstacle is checked at the sample times; beyond its prediction horizon it is ignored
    mov = np.array([[-5.0, 0.0, 1.0, 10.0, 0.0, 0.0, 0.3, 1.0]])  # passes x = 0 at t = 0.5 s
    obj, x = _single_sample_problem([0.0, 0.0, 1.0], obstacles=mov, obstacle_tmax=np.array([10.0]))
    assert obj.terms(x)["dynamic"] > 0
    obj, x = _single_sample_problem([0.0, 0.0, 1.0], obstacles=mov, obstacle_tmax=np.array([0.3]))
    assert obj.terms(x)["dynamic"] == 0.0


def test_static_penalty_uses_frs_radius_plus_ds():
    es = _esdf(0)
    # a free voxel centre about 0.8 m from the nearest obstacle
    idx = np.argwhere(np.abs(es.grid - 0.8) < 0.05)[0]
    p = es.origin + es.resolution * idx + 0.013
    d = float(es.distance(p)[0])
    assert d > 0.6
    common = dict(grid=es.grid, origin=es.origin, resolution=es.resolution, lambda_s=1.0, lambda_d=0.0)
    obj, x = _single_sample_problem(p, dq=np.array([d - 0.3 + 0.05]), d_s=0.3, **common)
    assert obj.terms(x)["static"] > 0
    obj, x = _single_sample_problem(p, dq=np.array([d - 0.3 - 0.05]), d_s=0.3, **common)
    assert obj.terms(x)["static"] == 0.0


_SETTINGS = dict(d_s=0.3, d_c=0.5, v_max=3.0, a_max=4.0, rho=100.0, lambda_s=1e4, lambda_d=1e4, lambda_f=1e4)


def test_bad_problem_data_is_rejected():
    head = np.zeros((3, 3))
    with pytest.raises(TypeError, match="rho"):  # the settings have no second default: the planner passes its config
        ob.ObjectiveProblem(head=head, tail=head, num_pieces=1, delta=0.1, dq=[0.3],
                            **{k: v for k, v in _SETTINGS.items() if k != "rho"})
    with pytest.raises(ValueError):
        ob.ObjectiveProblem(head=head, tail=head, num_pieces=1, delta=0.0, dq=[0.3], **_SETTINGS)
    with pytest.raises(ValueError):
        ob.ObjectiveProblem(head=head, tail=head, num_pieces=1, delta=0.1, dq=[np.nan], **_SETTINGS)
    with pytest.raises(ValueError):
        ob.ObjectiveProblem(head=np.full((3, 3), np.inf), tail=head, num_pieces=1, delta=0.1, dq=[0.3], **_SETTINGS)
    with pytest.raises(ValueError):
        ob.ObjectiveProblem(head=head, tail=head, num_pieces=2, delta=0.1, dq=[0.3], time_map="bounded",
                            t_lo=[1.0, 1.0], t_hi=[0.5, 2.0], **_SETTINGS)
    pb = ob.ObjectiveProblem(head=head, tail=head, num_pieces=2, delta=0.1, dq=[0.3], **_SETTINGS)
    with pytest.raises(ValueError):
        pb.pack(np.zeros((2, 3)), [1.0, 1.0])
    # non-finite variables give an infinite cost, never NaN
    f, g = ob.Objective(pb)(np.full(pb.num_vars, np.nan))
    assert f == np.inf


def test_cost_terms_are_declared_once_and_add_up_to_the_cost():
    """COST_TERMS names the terms (Objective.terms), their weight fields (in ObjectiveProblem and in the
    planner config) and the check statuses that retry them; the weighted terms are the whole cost."""
    import dataclasses

    from seal_planner.core.config import PlannerConfig

    pb, x = _problem(2, w_energy=1.0)
    obj = ob.Objective(pb)
    terms = obj.terms(x)
    assert tuple(terms) == ob.TERM_NAMES == tuple(t.name for t in ob.COST_TERMS)
    problem_fields = {f.name for f in dataclasses.fields(ob.ObjectiveProblem)}
    config_fields = {f.name for f in dataclasses.fields(PlannerConfig)}
    for t in ob.COST_TERMS:
        assert t.weight in problem_fields and (t.weight in config_fields or t.weight == "w_energy")
    assert ob.RETRY_WEIGHTS == {"clearance_violated": "lambda_s", "dynamic_clearance_violated": "lambda_d",
                                "limits_violated": "lambda_f"}
    assert all(terms[n] > 0 for n in ("static", "dynamic", "velocity", "acceleration"))  # every penalty active
    total = sum(getattr(pb, t.weight) * terms[t.name] for t in ob.COST_TERMS)
    assert obj(x)[0] == pytest.approx(total, rel=1e-12)
