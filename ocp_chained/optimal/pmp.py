"""Pontryagin's principle from a collocation solution: costates, Hamiltonian, residuals.

Sign convention
---------------
The Hamiltonian is ``H(t, x, u, lam) = L(x, u) + lam' f(t, x, u)`` with
``L = 1/2 (x'Qx + u'Ru)``; along an optimum ``x' = H_lam``, ``lam' = -H_x``, ``H_u = 0``
(where no input bound is active) and, at a free final state, ``lam(T) = S x(T)``.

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
* ``costate_residual_max``: max ``|lam' + H_x|`` at the collocation points, ``lam'`` from the
  costate polynomial through the interval's start value and its ``d`` collocation values
  (the state basis). For Radau points it is a discretisation error that decreases with the
  mesh size; Gauss-Legendre collocation is symplectic (its discrete adjoint is the same
  scheme), so for Legendre points it is at round-off level.
* ``transversality`` (free final state only, else ``None``): ``|lam(T) - S x(T)|`` with
  ``lam(T)`` the last interval's costate polynomial at ``T`` (for Radau points the stage
  costate of the last point): a genuine check, not the definition of ``lam(T)`` above.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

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
    """Hamiltonian and its derivatives on a collocation grid (CasADi maps, built once).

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
        H = problem.running_cost(x, u) + ca.dot(lam, f)
        fun = ca.Function("H", [t, x, u, lam, xd], [H, ca.gradient(H, u), ca.gradient(H, x)])
        self._at_points = fun.map(N * degree)
        self._at_mesh = fun.map(N + 1)
        self.autonomous = not (ca.depends_on(f, t) or problem.uses_reference_state)
        self._problem = problem

    @staticmethod
    def _eval(fun, t, x, u, lam, xd):
        H, Hu, Hx = fun(t.reshape(1, -1), x.T, u.T, lam.T, xd.T)
        return np.asarray(H).ravel(), np.asarray(Hu).T, np.asarray(Hx).T

    def summary(self, scheme, grid, lam_c, lam_mesh):
        """PMP residuals of a collocation solution.

        Parameters
        ----------
        scheme : CollocationScheme
        grid : dict
            ``h`` (N,) interval lengths; ``tc``, ``xc``, ``uc``, ``xdc``: times, states,
            controls and reference states at the ``N*d`` collocation points (rows);
            ``tm``, ``xm``, ``um``, ``xdm``: the same at the ``N+1`` mesh points.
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
        Lam = np.concatenate([lam_mesh[:-1, None, :], lam_c], axis=1)  # (N, d+1, nx)
        lam_dot = np.einsum("rj,krn->kjn", scheme.C, Lam) / grid["h"][:, None, None]
        resid = lam_dot.reshape(N * d, nx) + Hx
        transversality = None
        if p.xf is None:
            S = p.terminal_weight()
            target = np.zeros(nx) if S is None else np.asarray(S) @ grid["xm"][-1]
            transversality = float(np.linalg.norm(scheme.D @ Lam[-1] - target))
        scale = float(np.max(np.abs(Hm)))
        spread = float(np.max(Hm) - np.min(Hm))
        out = {
            "hamiltonian_spread": spread,
            "hamiltonian_relative_spread": spread / scale if scale > 0 else 0.0,
            "hamiltonian_spread_collocation": float(np.max(Hc) - np.min(Hc)),
            "hamiltonian_mean": float(np.mean(Hm)),
            "autonomous": self.autonomous,
            "stationarity_max": float(np.max(stat)),
            "costate_residual_max": float(np.max(np.abs(resid))),
            "transversality": transversality,
        }
        return out, Hm
