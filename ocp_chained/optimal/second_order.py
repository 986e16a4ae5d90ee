"""First- and second-order optimality conditions at an NLP point, checked independently of Ipopt.

An Ipopt return status says what Ipopt believes, under the options it was given; the
certificate of an ``"optimal"`` solution does not take it on trust. At the returned point
``(w, lambda_g, lambda_x)`` of ``min f(w) s.t. lbg <= g(w) <= ubg, lbx <= w <= ubx``:

First order (KKT)
    ``grad f + J' lambda_g + lambda_x = 0`` (CasADi's sign convention: a positive multiplier
    belongs to an active upper bound, a negative one to an active lower bound), primal
    feasibility, and each multiplier's sign matching the bound it sits at. The error is
    Ipopt's own measure: ``max(||grad L||_inf / s_d, primal violation, complementarity)``
    with the dual scaling ``s_d = max(100, ||lambda||_1 / (m + n)) / 100``, on the unscaled
    NLP. It must not exceed :data:`FIRST_ORDER_FRACTION` of the certificate's tolerance
    (``mesh.tolerance``) or :data:`FIRST_ORDER_FLOOR`, whichever is larger (an interior
    point's complementarity is about Ipopt's ``mu_min``, 1e-11, per pair), whatever Ipopt's own
    ``tol`` or termination options say: a loosened Ipopt tolerance does not loosen the
    certificate.

Second order
    The Hessian of the Lagrangian ``H`` has no direction of negative curvature on the null
    space of the active constraints ``A``: equality rows, inequality rows with a multiplier
    above :data:`ACTIVE_MULTIPLIER` (relative to the largest), and the variables at a bound
    with such a multiplier, which are removed (weakly active constraints are counted as
    inactive, the stricter test). By Finsler's lemma the reduced Hessian's eigenvalues lie
    above ``-tau`` when the penalised Hessian ``M + tau I``, ``M = H_FF + A_F' A_F /
    epsilon`` (``F`` the free variables), is positive definite for small ``epsilon``
    (:data:`PENALTY` and ``tau`` = :data:`FLATNESS`, both times ``max(1, max |H|)``). Its
    ``L D L'`` by QDLDL (stable without pivoting for a positive definite matrix) gives the
    inertia by Sylvester's law: a negative pivot is a descent direction, and the point is
    not called optimal. ``M - tau I`` counts the flat directions (curvature within
    ``+-tau``), reported but not failed: they are the minima that are not isolated, e.g.
    the phase of the chained form's optimal circle, a symmetry of the problem
    (``chained_steering``: one flat direction, curvature 2e-8, the next 5e-4). The KKT
    matrix ``[H, A'; A, 0]`` itself is not factorised: without pivoting its elimination
    cancels catastrophically where ``H`` has zero blocks (linear dynamics, states without
    a running cost).

A point that fails either test is not called optimal: :meth:`Collocation.solve
<ocp_chained.optimal.collocation.Collocation.solve>` sets ``"check_failed"`` with the reason.
The derivatives are those Ipopt used (the collocation's assembled ones, or the solver's
``nlp_grad_f``, ``nlp_jac_g``, ``nlp_hess_l``). A check costs about 10 ms at ``car_tracking``
N = 400 (a tenth of its solve; measured against the previous main: plain solve 0.092 ->
0.104 s), the symbolic factorisation kept per pattern (:data:`_FACTORS`). SciPy's sparse
matrices and QDLDL are imported with the module (0.12 s, once a process: with the solver,
not at a first optimum).
"""
from __future__ import annotations

import collections

import numpy as np
import qdldl
import scipy.sparse as sp

from ..fastcall import FastFunction

__all__ = ["OptimalityConditions", "ACTIVE_MULTIPLIER", "FIRST_ORDER_FRACTION", "FIRST_ORDER_FLOOR",
           "PENALTY", "FLATNESS"]

ACTIVE_MULTIPLIER = 1e-7
"""A bound or inequality is strongly active when its multiplier exceeds this times
``max(1, max |lambda|)``."""

FIRST_ORDER_FRACTION = 1e-2
"""The first-order error may be this fraction of the certificate's tolerance."""

FIRST_ORDER_FLOOR = 1e-10
"""... but is always allowed to reach this (interior-point complementarity, unscaled)."""

PENALTY = 1e-8
"""``epsilon`` of the penalised Hessian, relative to ``max(1, max |H|)``."""

FLATNESS = 1e-6
"""``tau``: a reduced-Hessian curvature within ``+-tau`` (relative to ``max(1, max |H|)``) is
flat; below ``-tau`` it is a descent direction."""

_S_MAX = 100.0  # Ipopt's s_max


class OptimalityConditions:
    """The first- and second-order conditions of one NLP (module docstring).

    The derivative Functions are evaluated through buffers (:class:`~ocp_chained.fastcall.FastFunction`),
    the sparse matrices are made from their nonzeros with index arrays made once, and the
    ``L D L'`` keeps its symbolic factorisation for the next check of the same pattern
    (:data:`_FACTORS`). Not thread-safe.

    Parameters
    ----------
    solver : casadi.Function
        The ``nlpsol`` whose derivatives are used (``nlp_grad_f``, ``nlp_jac_g``,
        ``nlp_hess_l``) when ``derivatives`` is not given.
    tolerance : float
        The certificate's tolerance (``mesh.tolerance``): the first-order error may be
        :data:`FIRST_ORDER_FRACTION` of it (at least :data:`FIRST_ORDER_FLOOR`).
    derivatives : dict, optional
        ``grad_f``, ``jac_g``, ``hess_lag``: the Functions the solver was given (nlpsol's
        signatures), e.g. :attr:`Collocation.derivative_functions
        <ocp_chained.optimal.collocation.Collocation.derivative_functions>`.
    """

    def __init__(self, solver, tolerance, derivatives=None):
        fns = derivatives or {"grad_f": solver.get_function("nlp_grad_f"), "jac_g": solver.get_function("nlp_jac_g"),
                              "hess_lag": solver.get_function("nlp_hess_l")}
        self._grad_f = FastFunction(fns["grad_f"], nonzeros=True)
        self._jac_g = FastFunction(fns["jac_g"], nonzeros=True)
        self._hess = FastFunction(fns["hess_lag"], nonzeros=True)
        self.limit = max(FIRST_ORDER_FRACTION * float(tolerance), FIRST_ORDER_FLOOR)
        self._J, self._H = _structure(fns["jac_g"].sparsity_out(1), fns["hess_lag"].sparsity_out(0))

    def check(self, w, p, lam_g, lam_x, bounds):
        """The two conditions at a point.

        Parameters
        ----------
        w, p, lam_g, lam_x : ndarray
            The primal point, the NLP parameters and the multipliers.
        bounds : dict
            ``lbx``, ``ubx``, ``lbg``, ``ubg``.

        Returns
        -------
        dict
            ``first_order_error``, ``first_order_limit``, ``negative_curvature`` (directions
            of curvature below ``-tau``; None on a zero pivot), ``flat_directions``,
            ``curvature_threshold`` (``tau``), ``active`` (the number of strongly active
            bounds and inequalities), ``verdict`` (``"pass"`` or ``"fail"``) and ``reason``
            (empty on a pass).
        """
        lbx, ubx, lbg, ubg = (np.asarray(bounds[k], dtype=float) for k in ("lbx", "ubx", "lbg", "ubg"))
        n, m = w.size, lam_g.size
        _, grad = self._grad_f(w, p)
        g, jnz = self._jac_g(w, p)
        rows_J, colind_J, shape_J = self._J
        J = sp.csc_matrix((jnz, rows_J, colind_J), shape=shape_J)
        grad_lag = grad + J.T @ lam_g + lam_x
        s_d = max(_S_MAX, (np.abs(lam_g).sum() + np.abs(lam_x).sum()) / max(1, m + n)) / _S_MAX
        primal = max(_excess(g, lbg, ubg), _excess(w, lbx, ubx))
        compl = max(_complementarity(g, lbg, ubg, lam_g), _complementarity(w, lbx, ubx, lam_x))
        error = max(float(np.abs(grad_lag).max(initial=0.0)) / s_d, primal, compl)
        limit = self.limit
        scale = max(1.0, float(np.abs(lam_g).max(initial=0.0)), float(np.abs(lam_x).max(initial=0.0)))
        rows = (lbg == ubg) | (np.abs(lam_g) > ACTIVE_MULTIPLIER * scale)
        free = ~((lbx == ubx) | (np.abs(lam_x) > ACTIVE_MULTIPLIER * scale))
        n_active = int(np.sum(rows & (lbg != ubg)) + np.sum(~free & (lbx != ubx)))
        take, indices, indptr, shape_H = self._H
        hnz = self._hess(w, p, 1.0, lam_g)[0]
        H = sp.csc_matrix((hnz[take], indices, indptr), shape=shape_H)
        A = J if rows.all() else J.tocsr()[rows].tocsc()
        if not free.all():
            H, A = H[free][:, free], A[:, free]
        nF = H.shape[0]
        h_max = max(1.0, float(np.abs(hnz).max(initial=0.0)))
        epsilon, tau = PENALTY * h_max, FLATNESS * h_max
        base = sp.triu(H + (A.T @ A) / epsilon, format="csc")  # (the upper triangle is what QDLDL reads)
        shift = tau * sp.eye(nF, format="csc")
        out = {"first_order_error": error, "first_order_limit": limit, "active": n_active}
        # pivots of M + tau I: a negative one is a descent direction of curvature below -tau
        inertia = self._inertia(base + shift)
        # pivots of M - tau I: its negative ones beyond those are flat directions (|curvature| < tau)
        below = self._inertia(base - shift)
        out["negative_curvature"] = None if inertia is None else inertia[1]
        out["flat_directions"] = None if below is None or inertia is None else below[1] - inertia[1]
        out["curvature_threshold"] = tau
        if error > limit:
            reason = (f"first-order conditions: the KKT error {error:.2e} exceeds {limit:.1e} "
                      f"({FIRST_ORDER_FRACTION:g} x the tolerance)")
        elif inertia is None or inertia[1]:
            reason = ("second-order conditions: the reduced Hessian of the Lagrangian is not positive "
                      "semidefinite (" + ("a zero pivot" if inertia is None else
                                          f"{inertia[1]} direction(s) of curvature below -{tau:.1e}") + ")")
        else:
            reason = ""
        out["verdict"] = "fail" if reason else "pass"
        out["reason"] = reason
        return out

    @staticmethod
    def _inertia(K):
        """``(positive, negative)`` eigenvalue counts of the symmetric matrix whose upper
        triangle ``K`` is (CSC) from its ``L D L'``, or None on a zero pivot (:func:`_factorised`)."""
        K.sort_indices()
        d = _factorised(K)
        if d is None or np.any(d == 0) or not np.all(np.isfinite(d)):
            return None
        return int(np.sum(d > 0)), int(np.sum(d < 0))


def _structure(Jsp, Hsp):
    """Index arrays of ``J`` (CSC from its nonzeros) and of the full symmetric ``H`` from its
    upper triangle's nonzeros (a fixed CSC pattern and, for each entry, the triangle's nonzero
    it takes); made once per pair of patterns (:data:`_STRUCTURES`)."""
    J_row, J_colind = np.array(Jsp.row(), dtype=np.int32), np.array(Jsp.colind(), dtype=np.int32)
    H_row, H_colind = np.array(Hsp.row(), dtype=np.int32), np.array(Hsp.colind(), dtype=np.int32)
    key = (Jsp.shape, Hsp.shape, J_row.tobytes(), J_colind.tobytes(), H_row.tobytes(), H_colind.tobytes())
    if key not in _STRUCTURES:
        n = Hsp.size1()
        c = np.repeat(np.arange(n), np.diff(H_colind))
        r = H_row.astype(int)
        off = r != c
        order = sp.csc_matrix((np.concatenate([np.arange(r.size), np.arange(r.size)[off]]) + 1.0,
                              (np.concatenate([r, c[off]]), np.concatenate([c, r[off]]))), shape=(n, n))
        order.sort_indices()
        if len(_STRUCTURES) >= _KEPT_FACTORS:
            _STRUCTURES.pop(next(iter(_STRUCTURES)))
        _STRUCTURES[key] = ((J_row, J_colind, Jsp.shape), (order.data.astype(int) - 1, order.indices, order.indptr, (n, n)))
    return _STRUCTURES[key]


_STRUCTURES = {}
"""The index arrays of :func:`_structure`, per pair of sparsity patterns (the last few)."""

_FACTORS = collections.OrderedDict()
"""Sparsity pattern of a penalised Hessian -> its ``qdldl.Solver``, the most recent
:data:`_KEPT_FACTORS`: the fill-reducing order and the symbolic factorisation (10 of the 12 ms
of a first factorisation at ``car_tracking`` N = 800) are made once per pattern, and the next
solve of an NLP of the same layout (another initial state, a refinement level, a sweep point)
refactorises numerically. The symbolic step depends on the pattern alone and the numeric one
recomputes every number, so a kept solver gives the bits a new one gives. Not thread-safe."""
_KEPT_FACTORS = 4


def _factorised(K):
    """The ``D`` of ``L D L'`` of the symmetric matrix whose upper triangle ``K`` is (CSC,
    sorted), or None on a zero pivot."""
    key = (K.shape[0], K.nnz, K.indptr.tobytes(), K.indices.tobytes())
    solver = _FACTORS.pop(key, None)
    try:
        if solver is None:
            solver = qdldl.Solver(K, upper=True)
        else:
            solver.update(K, upper=True)
        d = solver.factors()[1]
    except (ValueError, RuntimeError):
        return None
    _FACTORS[key] = solver
    while len(_FACTORS) > _KEPT_FACTORS:
        _FACTORS.popitem(last=False)
    return d


def _excess(v, lo, hi):
    return float(np.max(np.maximum(lo - v, v - hi), initial=0.0))


def _complementarity(v, lo, hi, lam):
    """``max |lambda_i| * distance to the bound its sign names`` (infinite bound: the multiplier itself)."""
    upper = np.where(lam > 0, hi - v, 0.0)
    lower = np.where(lam < 0, v - lo, 0.0)
    dist = np.where(np.isfinite(upper) & np.isfinite(lower), np.abs(upper) + np.abs(lower), 1.0)
    return float(np.max(np.abs(lam) * dist, initial=0.0))
