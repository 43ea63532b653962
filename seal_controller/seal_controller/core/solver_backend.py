"""The seam between :class:`~seal_controller.core.nmpc.Nmpc` and the numerical solver of its OCP.

A backend owns the solver built from an :class:`~seal_controller.core.ocp.Ocp` and two dicts of
preallocated numpy arrays: ``args`` (``x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0``: the NMPC writes
the warm start, parameters and bounds into them in place) and ``res`` (at least ``x`` (nw,), ``f``
(1,), ``g`` (ng,)). :meth:`SolverBackend.solve` runs the solver on ``args`` into ``res`` and returns
``(status text, iterations)``; it raises ``RuntimeError`` when the solver cannot run. Whether the
iterate is usable (finite, inside the bounds, small dynamics gaps) is checked by the NMPC, the same
for every backend.

Implementations (``solver`` in the NMPC config): ``rti`` (:class:`GaussNewtonRti`: one Gauss-Newton
step written out as one CasADi Function, hpipm for its QP), ``rti_sqpmethod`` (:class:`CasadiRti`: the
same step run by CasADi ``sqpmethod``, slower), both called through a ``Function.buffer()`` so no
numpy -> DM conversion happens per call, and no ``stats()`` call (~0.4 ms saved); ``sqp`` and ``ipopt``
(:class:`CasadiNlp`: converged solves, status and iteration count from ``stats()``). Another solver
(acados, a hand-written RTI, ...) is a class with the same three members, registered in
:data:`BACKENDS`.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from enum import StrEnum
from typing import Protocol

import numpy as np

from .ocp import Ocp

#: solver statuses that mean "the returned iterate may be used" (then the NMPC's own checks)
USABLE_STATUS = frozenset({"rti_step", "Solve_Succeeded", "Maximum_Iterations_Exceeded", "Solved_To_Acceptable_Level",
                           "Search_Direction_Becomes_Too_Small", "Maximum_Iterations_Reached"})


class SolveStatus(StrEnum):
    """What the command of one NMPC tick came from (a ``str``: compares equal to its value)."""

    OK = "ok"  #: this tick's solution
    FALLBACK_SHIFTED = "fallback_shifted"  #: the previous solution shifted to now (after a failure)
    FALLBACK_HOVER = "fallback_hover"  #: level hover (repeated failures or nothing to shift)


@dataclass(frozen=True)
class SolveStats:
    """Statistics of one NMPC tick; :meth:`before_first` (every field None) until the first solve. Readable as a
    mapping too (``stats["status"]``; ``stats.get(key, default)`` gives ``default`` for a None field), for logs."""

    solve_ms: float | None  #: [ms] wall time of the whole ``Nmpc.solve`` call
    status: SolveStatus | None
    solver_status: str | None  #: the backend's status (``rti_step``, ``Solve_Succeeded``, ``exception: ..``, ``.._invalid``)
    iterations: int | None  #: solver iterations (1 for RTI, 0 after an exception)
    cost: float | None  #: objective of the accepted iterate (NaN after a failure)
    reference_recomputed: bool | None  #: the flatness grid was evaluated this tick
    failures: int | None  #: consecutive failed ticks
    nlp_ms: float | None  #: [ms] the backend's solve alone
    solve_cpu_ms: float | None  #: [ms] thread CPU time of the call (excludes time preempted by other jobs)

    @classmethod
    def before_first(cls) -> SolveStats:
        return cls(**{f.name: None for f in fields(cls)})

    def __getitem__(self, key: str):
        return getattr(self, key)

    def get(self, key: str, default=None):
        v = getattr(self, key, None)
        return default if v is None else v

    def as_dict(self) -> dict:
        return asdict(self)


class SolverBackend(Protocol):
    """A solver of the OCP (module docstring)."""

    args: dict[str, np.ndarray]
    res: dict[str, np.ndarray]

    def solve(self) -> tuple[str, int]: ...


def _arrays(ocp: Ocp, solver) -> tuple[dict, dict]:
    args = {"x0": np.zeros(ocp.nw), "p": np.zeros(ocp.np), "lbx": ocp.lbx.copy(), "ubx": ocp.ubx.copy(),
            "lbg": ocp.lbg.copy(), "ubg": ocp.ubg.copy(), "lam_x0": np.zeros(ocp.nw), "lam_g0": np.zeros(ocp.ng)}
    res = {name: np.zeros(solver.numel_out(i)) for i, name in enumerate(solver.name_out())}
    return args, res


class CasadiRti:
    """One SQP iteration of CasADi ``sqpmethod`` + hpipm through a preallocated buffer (no ``stats()``)."""

    def __init__(self, ocp: Ocp):
        #: the CasADi Function run per call, inputs and outputs named as nlpsol's
        self.solver = self._build(ocp)
        self.args, self.res = _arrays(ocp, self.solver)
        self._buf, self._eval = self.solver.buffer()
        for i, name in enumerate(self.solver.name_in()):
            self._buf.set_arg(i, memoryview(self.args[name]))
        for i, name in enumerate(self.solver.name_out()):
            self._buf.set_res(i, memoryview(self.res[name]))

    @staticmethod
    def _build(ocp: Ocp):
        return ocp.make_solver("rti")

    def solve(self) -> tuple[str, int]:
        self._eval()
        return "rti_step", 1


class GaussNewtonRti(CasadiRti):
    """One Gauss-Newton SQP step written out as one CasADi Function instead of run by ``sqpmethod``: the
    same QP, the same full step, one Jacobian evaluation per call instead of two.

    CasADi's ``sqpmethod`` with ``max_iter=1`` evaluates ``nlp_jac_fg`` at the start of its loop, solves the
    QP, takes the step, then evaluates ``nlp_jac_fg`` *again* at the new point before its iteration limit
    stops it. :meth:`Ocp.rti_step <seal_controller.core.ocp.Ocp.rti_step>` is the step alone:

    1. ``jac_fg`` at the warm start ``w0 = args["x0"]``: ``f0``, ``grad f``, ``g0``, ``J``;
    2. hpipm on ``min 1/2 dw' H dw + grad f' dw`` s.t. ``lbx - w0 <= dw <= ubx - w0``,
       ``lbg - g0 <= J dw <= ubg - g0`` (``H = diag(hess_diag)``, constant);
    3. ``w = w0 + dw`` (full step); ``fg`` at ``w`` gives ``res["f"]`` and the true nonlinear dynamics gaps
       ``res["g"]`` that the NMPC's step check reads (a QP that failed leaves large gaps), at the cost of a
       function evaluation, not a Jacobian. ``res["lam_x"]``, ``res["lam_g"]`` are the QP's multipliers.

    Called through a ``Function.buffer()`` bound to ``args`` / ``res``. Same iterate as :class:`CasadiRti` to
    rounding (``tests/test_solver_backend.py``), less time per call (``seal_bench.py nmpc``)."""

    @staticmethod
    def _build(ocp: Ocp):
        return ocp.rti_step()


class CasadiNlp:
    """A converged CasADi solve (``sqp``: sqpmethod + hpipm; ``ipopt``), status and iterations from ``stats()``."""

    def __init__(self, ocp: Ocp, kind: str):
        self.solver = ocp.make_solver(kind)
        self.args, self.res = _arrays(ocp, self.solver)

    def solve(self) -> tuple[str, int]:
        sol = self.solver(**self.args)
        for k in self.res:
            self.res[k][:] = np.asarray(sol[k]).ravel()
        st = self.solver.stats()
        return str(st.get("return_status", "unknown")), int(st.get("iter_count", -1))


#: solver name (NMPC config ``solver``) -> backend factory ``(ocp) -> SolverBackend``
BACKENDS = {"rti": GaussNewtonRti, "rti_sqpmethod": CasadiRti, "sqp": lambda ocp: CasadiNlp(ocp, "sqp"), "ipopt": lambda ocp: CasadiNlp(ocp, "ipopt")}


def make_backend(ocp: Ocp, kind: str) -> SolverBackend:
    """The backend for ``kind`` (a key of :data:`BACKENDS`); ValueError for an unknown one."""
    if kind not in BACKENDS:
        raise ValueError(f"unknown NMPC solver '{kind}' (one of {', '.join(BACKENDS)})")
    return BACKENDS[kind](ocp)
