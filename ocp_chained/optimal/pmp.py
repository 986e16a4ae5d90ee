"""Pontryagin's principle from a collocation solution: costates, Hamiltonian, residuals.

Sign convention
---------------
The Hamiltonian is ``H(t, x, u, lam) = L(t, x, u) + lam' f(t, x, u)`` with ``L`` the
problem's running cost (:attr:`Problem.lagrange`); along an optimum ``x' = H_lam``,
``lam' = -H_x`` (off constrained arcs), ``H_u = 0`` (where no input bound is active) and,
on a free component of the final state, ``lam_i(T)`` is the derivative of the terminal cost
(plus the terminal constraints' multipliers); for a free final time
``H(T) = -d/dT (terminal cost)`` (``-1`` for minimum time).

Costates from the NLP multipliers
---------------------------------
The NLP (:mod:`ocp_chained.optimal.collocation`) writes the defect of collocation point
``j`` of interval ``k`` as ``g_kj = h_k f(t_kj, X_kj, U_kj) - sum_r C_rj X_kr`` and
CasADi's Lagrangian is ``J + mu' g``. Stationarity in ``U_kj`` reads
``h_k b_j (L_u + f_u' mu_kj / b_j) = 0``, so

* at the collocation points ``lam(t_kj) = mu_kj / b_j``: the multiplier divided by the
  quadrature weight ``h_k b_j`` of the point, times ``h_k`` because the defect is written
  per interval rather than per unit time (``mu_kj / (h_k b_j)`` would be the costate of a
  defect ``f - x'``). ``H_u = 0`` holds there up to Ipopt's tolerance. These are the
  stage values of the discrete adjoint scheme and converge with the stage order (about
  ``d``);
* at the start of interval ``k``, ``lam(t_k) = -(sum_j C_0j mu_kj + D_0 nu_k)``, the
  multiplier that a continuity constraint ``X_k0 - X_k-1,end = 0`` would carry (for
  ``k = 0`` it is minus the multiplier of ``X(t0) = x0``; ``nu_k`` is the multiplier of
  the Legendre continuity constraint, zero for Radau points); at ``T``,
  ``lam(T) = S x(T) + eta`` (``eta``: multiplier of ``X(T) = xf``). These mesh-point
  values are superconvergent (order ``2d - 1`` for Radau, ``2d`` for Legendre points, like
  the states); the tests check both kinds against ``P(t) x(t)`` of the LQR problem.

Residuals
---------
* ``hamiltonian_spread``: max - min of ``H`` over the mesh points, with the mesh-point
  states and costates and the control polynomial's value there (an error ``du`` in ``u``
  changes ``H`` by ``O(du^2)`` since ``H_u = 0``). ``hamiltonian_spread_collocation`` is the
  same over the collocation points with the stage costates (error of order ``d``). For an
  autonomous problem ``H`` is constant in time; for a time-varying one (tracking: ``u_d(t)``
  in the dynamics) both are still reported, with ``autonomous = False``, but they are not
  expected to vanish.
* ``stationarity_max``: max ``|H_u|`` at the collocation points; for an input component on
  a bound only the part of wrong sign counts (``H`` must not decrease into the feasible
  side).
* ``costate_residual_max``: max ``|lam' + H_x + nu|`` at the collocation points, ``lam'``
  from the costate polynomial through the interval's start value and its ``d`` collocation
  values (the state basis), ``nu`` the state-bound multipliers per unit time
  (``lam_x / (h b_j)``), over the intervals off the ``constrained_arcs`` (runs of intervals
  with an active state bound or path constraint, widened by one interval on each side,
  where the junctions and the costate's jumps are); ``costate_residual_on_arcs`` is the
  same on them. For Radau points it is a discretisation error that decreases with the
  mesh size; Gauss-Legendre collocation is symplectic (its discrete adjoint is the same
  scheme), so for Legendre points it is at round-off level.
* ``hamiltonian_relative_spread``: the spread over ``hamiltonian_scale`` =
  ``max(max |H|, |J| / (T - t0))``, a scale that does not vanish when the optimal ``H`` is 0.
* ``free_time_transversality`` (free final time only): ``|H(T) + d/dT terminal cost|`` over
  the same scale.
* ``transversality`` (some component of ``x(T)`` free, else ``None``): the norm over the free
  components of ``lam(T)`` from the last interval's costate polynomial at ``T`` (for Radau
  points the stage costate of the last point) minus the terminal condition from the
  multipliers: a genuine check, not the definition of ``lam(T)`` above.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..fastcall import FastFunction

__all__ = ["costates_from_multipliers", "PMPCheck"]

_BOUND_TOL = 1e-6  # relative distance below which an input counts as on its bound


def costates_from_multipliers(scheme, mu, nu=None, lam_final=None):
    """Costates from the collocation-defect and continuity multipliers.

    Parameters
    ----------
    scheme : CollocationScheme
    mu : ndarray, shape (N, d, nx)
        Multipliers of the defects ``g_kj`` (module docstring).
    nu : ndarray, shape (N, nx), optional
        Multipliers of the continuity constraints (Legendre points only).
    lam_final : ndarray, shape (nx,)
        ``lam(T) = S x(T) + eta``.

    Returns
    -------
    lam_c : ndarray, shape (N, d, nx)
        Costates at the collocation points.
    lam_mesh : ndarray, shape (N+1, nx)
        Costates at the mesh points.
    """
    lam_c = mu / scheme.b[None, :, None]
    lam_start = -np.einsum("j,kjn->kn", scheme.C[0], mu)
    if nu is not None:
        lam_start = lam_start - scheme.D[0] * nu
    return lam_c, np.vstack([lam_start, lam_final])


class PMPCheck:
    """Hamiltonian and its derivatives on a collocation grid (CasADi maps, built once and
    called through buffers, so one instance is not thread-safe).

    Parameters
    ----------
    problem : Problem
    N, degree : int
        Mesh intervals and collocation points per interval.
    """

    def __init__(self, problem, N, degree):
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", problem.nx)
        u = ca.SX.sym("u", problem.nu)
        lam = ca.SX.sym("lam", problem.nx)
        xd = ca.SX.sym("xd", problem.nxd)
        f = problem.dynamics(t, x, u, xd)
        H = problem.lagrange(t, x, u) + ca.dot(lam, f)
        fun = ca.Function("H", [t, x, u, lam, xd], [H, ca.gradient(H, u), ca.gradient(H, x)])
        # through buffers: the numpy <-> DM conversions of a plain call were most of the time
        self._at_points = FastFunction(fun.map(N * degree))
        self._at_mesh = FastFunction(fun.map(N + 1))
        self._path = None if problem.path is None else FastFunction(problem.path.map(N * degree))
        self.autonomous = not (ca.depends_on(f, t) or ca.depends_on(problem.lagrange(t, x, u), t)
                               or problem.uses_reference_state)
        self._problem = problem

    @staticmethod
    def _eval(fun, t, x, u, lam, xd):
        H, Hu, Hx = fun(t, x.T, u.T, lam.T, xd.T)
        return H.ravel(), Hu.T, Hx.T

    def _constrained(self, grid, N, d):
        """Collocation points (N, d) on a constrained arc: an active state bound or path constraint."""
        p = self._problem
        xc = grid["xc"]
        tol_lo = _BOUND_TOL * (1.0 + np.abs(np.where(np.isfinite(p.x_min), p.x_min, 0.0)))
        tol_hi = _BOUND_TOL * (1.0 + np.abs(np.where(np.isfinite(p.x_max), p.x_max, 0.0)))
        on = np.any((xc <= p.x_min + tol_lo) | (xc >= p.x_max - tol_hi), axis=1)
        lam_x = grid.get("lam_x_states")
        if lam_x is not None:
            scale = 1.0 + float(np.max(np.abs(lam_x)))
            on |= np.any(np.abs(lam_x.reshape(N * d, -1)) > 1e-9 * scale, axis=1) & \
                np.any(np.isfinite(p.x_min) | np.isfinite(p.x_max))
        g = None
        if self._path is not None:
            g = self._path(grid["tc"], xc.T, grid["uc"].T)[0].T
            on |= np.any(g >= -_BOUND_TOL * (1.0 + np.abs(g).max()), axis=1)
        return on.reshape(N, d), g

    def summary(self, scheme, grid, lam_c, lam_mesh):
        """PMP residuals of a collocation solution.

        Parameters
        ----------
        scheme : CollocationScheme
        grid : dict
            ``h`` (N,) interval lengths; ``tc``, ``xc``, ``uc``, ``xdc``: times, states,
            controls and reference states at the ``N*d`` collocation points (rows);
            ``tm``, ``xm``, ``um``, ``xdm``: the same at the ``N+1`` mesh points; optional
            ``fixed`` (components of ``x(T)`` that are fixed), ``lam_x_states`` (bound
            multipliers of the collocation states), ``cost`` (``J``) and ``dT``
            (``d/dT`` of the terminal cost, free final time only).
        lam_c : ndarray, shape (N, d, nx)
        lam_mesh : ndarray, shape (N+1, nx)

        Returns
        -------
        summary : dict
            See the module docstring for the keys.
        H : ndarray, shape (N+1,)
            The Hamiltonian at the mesh points.
        """
        p = self._problem
        N, d, nx = lam_c.shape
        Hc, Hu, Hx = self._eval(self._at_points, grid["tc"], grid["xc"], grid["uc"],
                                lam_c.reshape(N * d, nx), grid["xdc"])
        Hm = self._eval(self._at_mesh, grid["tm"], grid["xm"], grid["um"], lam_mesh, grid["xdm"])[0]
        uc = grid["uc"]
        tol_lo = _BOUND_TOL * (1.0 + np.abs(np.where(np.isfinite(p.u_min), p.u_min, 0.0)))
        tol_hi = _BOUND_TOL * (1.0 + np.abs(np.where(np.isfinite(p.u_max), p.u_max, 0.0)))
        stat = np.where(uc <= p.u_min + tol_lo, np.maximum(0.0, -Hu),
                        np.where(uc >= p.u_max - tol_hi, np.maximum(0.0, Hu), np.abs(Hu)))
        on_arc, _ = self._constrained(grid, N, d)
        arc_interval = on_arc.any(axis=1)
        # an arc's neighbours hold its junctions (costate jumps): exclude them too
        near = arc_interval | np.r_[arc_interval[1:], False] | np.r_[False, arc_interval[:-1]]
        Lam = np.concatenate([lam_mesh[:-1, None, :], lam_c], axis=1)  # (N, d+1, nx)
        lam_dot = np.einsum("rj,krn->kjn", scheme.C, Lam) / grid["h"][:, None, None]
        Hx = Hx.reshape(N, d, nx)
        if grid.get("lam_x_states") is not None:  # state-bound multipliers, per unit time
            Hx = Hx + grid["lam_x_states"] / (grid["h"][:, None, None] * scheme.b[None, :, None])
        resid = np.abs(lam_dot + Hx).max(axis=(1, 2))
        stat_pts = stat.reshape(N, d, -1).max(axis=2)
        off = ~near
        transversality = None
        fixed = grid.get("fixed", np.zeros(nx, bool) if p.xf is None else ~np.isnan(p.xf))
        free = ~fixed
        if free.any():
            transversality = float(np.linalg.norm((scheme.D @ Lam[-1] - lam_mesh[-1])[free]))
        span = grid["tm"][-1] - grid["tm"][0]
        cost = grid.get("cost")
        scale = max(float(np.max(np.abs(Hm))), abs(cost) / span if cost is not None else 0.0, 1e-300)
        spread = float(np.max(Hm) - np.min(Hm))
        out = {
            "hamiltonian_spread": spread,
            "hamiltonian_scale": scale,
            "hamiltonian_relative_spread": spread / scale,
            "hamiltonian_spread_collocation": float(np.max(Hc) - np.min(Hc)),
            "hamiltonian_mean": float(np.mean(Hm)),
            "autonomous": self.autonomous,
            "stationarity_max": float(np.max(stat_pts[~on_arc], initial=0.0)),
            "costate_residual_max": float(np.max(resid[off], initial=0.0)),
            "costate_residual_on_arcs": float(np.max(resid[near], initial=0.0)) if near.any() else None,
            "constrained_arcs": _arcs(grid["tm"], near),
            "transversality": transversality,
            "free_time_transversality": None,
        }
        if grid.get("dT") is not None:  # H(T) = -d/dT (terminal cost incl. the time weight)
            out["free_time_transversality"] = float(abs(Hm[-1] + grid["dT"]) / scale)
        return out, Hm


def _arcs(mesh, flags):
    """Time spans ``[[t_a, t_b], ...]`` of the runs of flagged intervals."""
    arcs, k, N = [], 0, flags.size
    while k < N:
        if flags[k]:
            j = k
            while j + 1 < N and flags[j + 1]:
                j += 1
            arcs.append([float(mesh[k]), float(mesh[j + 1])])
            k = j + 1
        else:
            k += 1
    return arcs
