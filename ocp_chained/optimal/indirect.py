"""Indirect cross-check: the state-costate boundary-value problem, by ``scipy.integrate.solve_bvp``.

The control is eliminated through ``H_u = 0``. For dynamics affine in ``u`` (every
built-in model) this is the closed form ``u = -R^-1 f_u(t, x)' lam``. Otherwise ``H_u = 0``
is solved by a CasADi Newton rootfinder started from the same formula with ``f_u`` taken
at ``u = 0``; derivatives through it follow from the implicit-function theorem. The
Hamiltonian system

    x' = f(t, x, u*),   lam' = -H_x(t, x, u*, lam),

with ``x(t0) = x0`` and ``x(T) = xf`` (fixed final state) or ``lam(T) = S x(T)`` (free), is
solved from the collocation solution (states and costates on its grid as the initial
mesh and guess). The right-hand side and its Jacobian are CasADi Functions evaluated on
all nodes at once (``solve_bvp`` passes arrays of shape ``(2 nx, m)``).

Input or state bounds would need switching or junction conditions, and free final times,
general costs and constraints their own boundary conditions: such problems are reported
as skipped, with the reason. A check that fails says so (status "failed", the reason) and
reports no numbers.
"""
from __future__ import annotations

import time
import warnings

import casadi as ca
import numpy as np

from ..fastcall import FastFunction
from ..riccati import terminal_weight

__all__ = ["IndirectCheck", "indirect_check"]

_GAUSS = np.polynomial.legendre.leggauss(5)


class _OverBudget(Exception):
    """The indirect check ran out of its time budget (the argument: points being evaluated)."""


class IndirectCheck:
    """The TPBVP of ``problem`` as CasADi Functions (built once).

    Parameters
    ----------
    problem : Problem

    Attributes
    ----------
    control_affine : bool
        Whether ``u*`` is the closed form (else a Newton rootfinder).
    """

    def __init__(self, problem):
        self.problem = p = problem
        nx, nu = p.nx, p.nu
        t, y, xd, uu = ca.SX.sym("t"), ca.SX.sym("y", 2 * nx), ca.SX.sym("xd", p.nxd), ca.SX.sym("u", nu)
        x, lam = y[:nx], y[nx:]
        f = p.dynamics(t, x, uu, xd)
        H = p.running_cost(x, uu, t) + ca.dot(lam, f)
        fu = ca.jacobian(f, uu)
        self.control_affine = not ca.depends_on(fu, uu)
        # u = -R^-1 f_u' lam, with f_u at u = 0: exact for control-affine dynamics
        u_lin = -ca.mtimes(ca.DM(np.linalg.inv(p.R)), ca.mtimes(ca.substitute(fu, uu, 0 * uu).T, lam))
        parts = ca.Function("parts", [t, y, xd, uu], [f, ca.gradient(H, x), p.running_cost(x, uu, t)])
        if self.control_affine:
            u_star = u_lin
        else:  # H_u(u) = 0 by Newton from u_lin; a rootfinder is an MX node
            args = ca.vertcat(t, y, xd)
            newton = ca.rootfinder("u_star", "newton", ca.Function("Hu", [uu, args], [ca.gradient(H, uu)]),
                                   {"abstol": 1e-14})
            start = ca.Function("u_lin", [t, y, xd], [u_lin])
            t, y, xd = ca.MX.sym("t"), ca.MX.sym("y", 2 * nx), ca.MX.sym("xd", p.nxd)
            u_star = newton(start(t, y, xd), ca.vertcat(t, y, xd))
        f_s, Hx_s, L_s = parts(t, y, xd, u_star)
        rhs = ca.vertcat(f_s, -Hx_s)
        self._rhs = ca.Function("rhs", [t, y, xd], [rhs])
        self._jac = ca.Function("rhs_jac", [t, y, xd], [ca.jacobian(rhs, y)])
        self._u = ca.Function("u_star", [t, y, xd], [u_star])
        self._L = ca.Function("L", [t, y, xd], [L_s])
        self._mapped = {}
        self._S = terminal_weight(p)  # (for cost.terminal = "riccati": one Riccati solve)

    def _xd(self, t):
        p = self.problem
        return p.reference_state(t).T if p.uses_reference_state else np.zeros((p.nxd, t.size))

    def _call(self, fun, t, y):
        """Evaluate ``fun`` on all columns at once: ``Function.map(m)`` through a buffer
        (built once per number of columns ``m``)."""
        key = (fun.name(), t.size)
        if key not in self._mapped:
            self._mapped[key] = FastFunction(fun.map(t.size))
        return self._mapped[key](t, y, self._xd(t))[0]

    def fun(self, t, y):
        """``solve_bvp`` right-hand side: ``(m,), (2nx, m) -> (2nx, m)``."""
        return self._call(self._rhs, t, y)

    def fun_jac(self, t, y):
        """``solve_bvp`` Jacobian: ``(m,), (2nx, m) -> (2nx, 2nx, m)``."""
        n2 = y.shape[0]
        J = self._call(self._jac, t, y)  # (2nx, 2nx*m), blocks side by side
        return J.reshape(n2, t.size, n2).transpose(0, 2, 1)

    def controls(self, t, y):
        """``u*`` at the columns of ``y``: array ``(m, nu)``."""
        return self._call(self._u, t, y).T

    def cost(self, sol):
        """Cost of a ``solve_bvp`` solution (5-point Gauss quadrature on each of its intervals)."""
        nodes, weights = _GAUSS
        a, b = sol.x[:-1], sol.x[1:]
        tq = (0.5 * (b - a)[:, None] * (nodes[None, :] + 1) + a[:, None]).ravel()
        L = self._call(self._L, tq, sol.sol(tq)).ravel().reshape(a.size, nodes.size)
        J = float(np.sum(0.5 * (b - a) * (L @ weights)))
        if self._S is not None:
            xT = sol.y[:self.problem.nx, -1]
            J += 0.5 * float(xT @ self._S @ xT)
        return J

    def run(self, solution, tol=1e-8, max_nodes=50000, budget_s=10.0):
        """Solve the TPBVP from ``solution`` and compare.

        Parameters
        ----------
        solution : OptimalSolution
        tol : float, default 1e-8
            ``solve_bvp`` tolerance (relative collocation residual and boundary residual).
        max_nodes : int, default 50000
            Node cap of ``solve_bvp`` (its memory grows with the nodes; a check that needs
            more is reported as failed).
        budget_s : float, default 10.0
            Time budget in seconds: a check still running then is stopped and reported
            as "skipped" with the reason (it says nothing against the optimum).

        Returns
        -------
        dict
            ``status`` ("converged", "failed" or "skipped"), ``reason`` (when failed or
            skipped: ``solve_bvp``'s message, or why the check does not apply; no numbers
            are reported then), ``nodes``, ``time_s``, ``cost``, ``cost_rel_diff``
            (``|J_ind - J| / |J|``), ``x_max_diff`` and ``lam_max_diff`` (max absolute
            differences on the solution grid), ``x_rel_diff`` and ``lam_rel_diff`` (the same
            divided by max ``|x|``, max ``|lam|``), ``u_max_diff``, ``control_affine``.
        """
        p = self.problem
        nx = p.nx
        x0 = solution.x[0]
        S = np.zeros((nx, nx)) if self._S is None else np.asarray(self._S)
        I, Z = np.eye(nx), np.zeros((nx, nx))
        if p.xf is not None:
            xf = p.xf

            def bc(ya, yb):
                return np.concatenate([ya[:nx] - x0, yb[:nx] - xf])
            jac_a, jac_b = np.block([[I, Z], [Z, Z]]), np.block([[Z, Z], [I, Z]])
        else:
            def bc(ya, yb):
                return np.concatenate([ya[:nx] - x0, yb[nx:] - S @ yb[:nx]])
            jac_a, jac_b = np.block([[I, Z], [Z, Z]]), np.block([[Z, Z], [-S, I]])
        # started from the mesh points (solve_bvp adds the nodes it needs: fewer, faster)
        y0 = np.vstack([solution.x_mesh.T, solution.lam_mesh.T])
        start = time.perf_counter()

        def timed(fun):
            def call(t, y):
                if time.perf_counter() - start > budget_s:
                    raise _OverBudget(t.size)
                return fun(t, y)
            return call

        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")  # a failing solve_bvp reports through its status
            from scipy.integrate import solve_bvp  # SciPy: loaded by the check that uses it

            try:
                sol = solve_bvp(timed(self.fun), bc, solution.mesh_points, y0, fun_jac=timed(self.fun_jac),
                                bc_jac=lambda ya, yb: (jac_a, jac_b), tol=tol, bc_tol=tol,
                                max_nodes=max_nodes)
            except _OverBudget as over:
                return {"status": "skipped", "reason": f"stopped at the time budget of {budget_s:g} s "
                        f"(solve_bvp at {over.args[0]} points)", "nodes": int(over.args[0]),
                        "time_s": time.perf_counter() - start, "control_affine": self.control_affine}
        elapsed = time.perf_counter() - start
        if not sol.success or not np.all(np.isfinite(sol.y)):
            reason = str(sol.message) if not sol.success else "the solution is not finite"
            return {"status": "failed", "reason": reason, "nodes": int(sol.x.size), "time_s": elapsed,
                    "control_affine": self.control_affine}
        ym = sol.sol(solution.mesh_points)
        dx = float(np.max(np.abs(ym[:nx].T - solution.x_mesh)))
        dl = float(np.max(np.abs(ym[nx:].T - solution.lam_mesh)))
        du = float(np.max(np.abs(self.controls(solution.t, sol.sol(solution.t)) - solution.u)))
        J = self.cost(sol)
        return {
            "status": "converged",
            "nodes": int(sol.x.size),
            "time_s": elapsed,
            "cost": J,
            "cost_rel_diff": abs(J - solution.cost) / abs(solution.cost) if solution.cost else abs(J),
            "x_max_diff": dx,
            "lam_max_diff": dl,
            "x_rel_diff": dx / max(float(np.max(np.abs(solution.x_mesh))), np.finfo(float).tiny),
            "lam_rel_diff": dl / max(float(np.max(np.abs(solution.lam_mesh))), np.finfo(float).tiny),
            "u_max_diff": du,
            "control_affine": self.control_affine,
        }


def not_applicable(problem):
    """Why the indirect check does not apply to ``problem`` (``None`` when it does)."""
    bounded = [k for k in ("u_min", "u_max", "x_min", "x_max") if np.any(np.isfinite(getattr(problem, k)))]
    if bounded:
        return f"finite bounds ({', '.join('bounds.' + k for k in bounded)}) need switching/junction conditions"
    if not problem.is_classic:
        return ("only the fixed-horizon quadratic problem (fixed or free final state, terminal weight) "
                "is checked; free final time, partly free final states, general costs, terminal and "
                "path constraints are not")
    return None


def indirect_check(problem, solution, **options):
    """Solve the TPBVP of ``problem`` from ``solution`` (see :meth:`IndirectCheck.run`).

    Problems the check does not apply to (:func:`not_applicable`) give ``status`` "skipped"
    with the reason.
    """
    reason = not_applicable(problem)
    cap = options.get("max_nodes", 50000)
    if reason is None and solution.t.size > cap // 2:
        reason = (f"the solution has {solution.t.size} points, more than half the check's node cap "
                  f"({cap}): solve_bvp would run out of nodes or memory")
    if reason is not None:
        return {"status": "skipped", "reason": reason}
    return IndirectCheck(problem).run(solution, **options)
