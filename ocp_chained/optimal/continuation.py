"""Newton continuation: a point's optimum from a neighbouring point's, for sweeps.

For a collocation NLP whose constraints are all equalities and whose variables have no
bounds (e.g. ``car_tracking``), the optimum ``(w*, lambda*)`` at the NLP parameters ``p``
(the initial state) solves the KKT equations

    F(w, lambda; p) = [grad f(w; p) + J(w; p)' lambda ;  g(w; p)] = 0,

and is a strict local minimum where the KKT matrix ``K = [H, J'; J, 0]`` (``H`` the
Hessian of the Lagrangian ``f + lambda' g``) has the inertia ``(n, m, 0)``: ``n``
positive and ``m`` negative eigenvalues, i.e. a positive definite reduced Hessian (the
second-order sufficient condition). From the optimum of a neighbouring point, Newton's
method on ``F`` at the new ``p`` converges quadratically; with the factorisation made at
the neighbour's optimum its first step is the tangent predictor (the sensitivity
``dw*/dp`` times the change of ``p``).

Linear algebra
--------------
``K`` is regularised as Ipopt regularises a singular one (``[H + delta I, J'; J, -delta I]``,
``delta`` = :data:`REGULARISATION`: the steps are those of a slightly perturbed Newton
matrix, which the iteration corrects; a reduced-Hessian eigenvalue above about
``-delta`` counts as positive) and factorised by QDLDL (``qdldl``: a sparse ``L D L'``; the fill-
reducing order and the symbolic factorisation are made once per NLP, each refactorisation
is numeric only: 0.5 ms for ``car_tracking`` at N = 400, 12 000 unknowns, against 10 ms
for SuperLU's LU); the signs of ``D`` are the inertia (Sylvester's law). A factorisation
is reused while it contracts (chord steps); a step that does not reduce the error
:data:`CONTRACTION` -fold refactorises at the new iterate.

Certificate
-----------
A point is converged when (i) Ipopt's optimality error, on the same quantities, is at most
the preset's ``tol``: ``max(||grad L||_inf / s_d, ||g - g_bound||_inf)`` with Ipopt's dual
scaling ``s_d = max(100, ||lambda||_1 / m) / 100`` (unscaled by the NLP scaling, whose
factors are at most 1: at least as strict as Ipopt's test), and (ii) a KKT matrix
factorised in this solve near the solution has the inertia ``(n, m, 0)``, the second-order
sufficient condition: one made at an iterate whose optimality error was at most
:data:`INERTIA_ERROR`, else one made at the converged point (Ipopt's last factorisation
with the right inertia, likewise, is that of its last step's start, not of the point it
returns). Its solution is then
made as Ipopt's are (:meth:`Collocation.solve`: mesh error estimate, costates, PMP
summary, status), with ``method = "newton"``. Anything else (no convergence in
:data:`MAX_STEPS` steps, an error that grows under a fresh factorisation, a wrong inertia,
a zero pivot) returns ``None``, and the caller falls back to Ipopt (a sweep: warm from the
same neighbour, then cold).

The object is stateful (the last factorisation is reused by the next call): results depend
on the sequence of calls, to round-off; :meth:`NewtonContinuation.reset` starts afresh (a
sweep does so at every chunk, whose points run in a fixed order). Not thread-safe.
"""
from __future__ import annotations

import time

import numpy as np

from ..fastcall import FastFunction

__all__ = ["NewtonContinuation", "continuation_unavailable", "REGULARISATION", "CONTRACTION",
           "MAX_STEPS", "INERTIA_ERROR"]

REGULARISATION = 1e-8
"""``delta`` of the regularised KKT matrix ``[H + delta I, J'; J, -delta I]``."""

CONTRACTION = 0.01
"""A step must reduce the optimality error by this factor, else the next step refactorises."""

MAX_STEPS = 12
"""Newton (or chord) steps before giving up."""

INERTIA_ERROR = 1e-3
"""The certificate's inertia is that of a factorisation made in the solve at an iterate whose
optimality error is at most this (else one is made at the converged point)."""

_S_MAX = 100.0  # Ipopt's s_max (the dual-infeasibility scaling threshold)


def continuation_unavailable(coll):
    """Why :class:`NewtonContinuation` cannot serve ``coll`` (a text), or None when it can."""
    if coll.derivative_functions is None:
        return "it needs the assembled derivatives (derivatives='assembled', expand=False)"
    if coll._npath:
        return "the problem has path constraints (inequalities)"
    bounds = coll.nlp_arguments(coll.problem.x0)
    if np.isfinite(bounds["lbx"]).any() or np.isfinite(bounds["ubx"]).any():
        return "the NLP has bounded variables (state, input or final-time bounds)"
    return None


class NewtonContinuation:
    """Newton's method on the KKT equations of ``coll``'s NLP (module docstring).

    Parameters
    ----------
    coll : Collocation
        Its NLP must qualify (:func:`continuation_unavailable` is None).
    """

    def __init__(self, coll):
        why = continuation_unavailable(coll)
        if why is not None:
            raise ValueError(f"Newton continuation: not for this NLP: {why}")
        import scipy.sparse as sp
        self.coll = coll
        fns = coll.derivative_functions
        self._kkt = FastFunction(coll.kkt_residual())
        self._jac = FastFunction(fns["jac_g"], nonzeros=True)
        self._hess = FastFunction(fns["hess_lag"], nonzeros=True)
        Jsp, Hsp = fns["jac_g"].sparsity_out(1), fns["hess_lag"].sparsity_out(0)
        self.n, self.m = n, m = Jsp.size2(), Jsp.size1()
        # upper triangle of [H + delta I, J'; J, -delta I], its values a sum over sources
        # (H's nonzeros, J's nonzeros, the regularisation), one slot per structural entry
        hr, hc = (np.array(a, dtype=int) for a in Hsp.get_triplet())
        jr, jc = (np.array(a, dtype=int) for a in Jsp.get_triplet())
        diag = np.arange(n + m)
        rows = np.concatenate([hr, jc, diag])
        cols = np.concatenate([hc, n + jr, diag])
        self._reg = np.concatenate([np.full(n, REGULARISATION), np.full(m, -REGULARISATION)])
        order = np.lexsort((rows, cols))  # column-major, as CSC stores them
        key = cols[order] * (n + m) + rows[order]
        unique, self._slot = np.unique(key, return_inverse=True)
        self._source = order
        indptr = np.searchsorted(unique // (n + m), np.arange(n + m + 1))
        self._K = sp.csc_matrix((np.ones(unique.size), unique % (n + m), indptr), shape=(n + m, n + m))
        self._solver = None  # qdldl.Solver: its symbolic factorisation is kept across resets
        self.reset()

    def reset(self):
        """Forget the last factorisation (the next call starts by making one)."""
        self._factorised = False

    def _kkt_values(self, w, P, lam):
        h, j = self._hess(w, P, 1.0, lam)[0], self._jac(w, P)[1]
        values = np.concatenate([h, j, self._reg])[self._source]
        return np.bincount(self._slot, weights=values, minlength=self._K.nnz)

    def _factorise(self, w, P, lam):
        """Factorise K at ``(w, lam)``; False on a zero pivot."""
        import qdldl
        self._K.data = self._kkt_values(w, P, lam)
        try:
            if self._solver is None:
                self._solver = qdldl.Solver(self._K, upper=True)  # (the order, once per NLP)
            else:
                self._solver.update(self._K, upper=True)
        except (ValueError, RuntimeError):
            self._factorised = False
            return False
        self._factorised = True
        return True

    def _inertia_ok(self):
        d = self._solver.factors()[1]
        return int(np.sum(d > 0)) == self.n and int(np.sum(d < 0)) == self.m

    def _residual(self, w, P, lam, g_target):
        """``(F, error)`` at ``(w, lam)``; the objective there is kept in ``self._f``."""
        grad_lag, g, f = self._kkt(w, P, 1.0, lam)
        self._f = float(f[0, 0])
        r = np.concatenate([grad_lag.ravel(), g.ravel() - g_target])
        s_d = max(_S_MAX, float(np.abs(lam).sum()) / max(1, self.m)) / _S_MAX
        error = max(float(np.abs(r[:self.n]).max(initial=0.0)) / s_d, float(np.abs(r[self.n:]).max(initial=0.0)))
        return r, error

    def solve(self, x0, start):
        """The optimum at ``x0`` by Newton's method from ``start``'s, or None (module docstring).

        Parameters
        ----------
        x0 : array_like
            The initial state.
        start : OptimalSolution
            A converged solution of the same NLP (its ``nlp`` vectors).

        Returns
        -------
        OptimalSolution or None
            ``method`` ``"newton"``, ``iterations`` the Newton and chord steps,
            ``ipopt_status`` ``"not run"``; its status, mesh error and PMP summary are
            computed as for Ipopt's solutions (:meth:`Collocation.solve`). None when the
            continuation did not converge with the certificate.
        """
        coll = self.coll
        x0 = coll.initial_state(x0)
        nlp = getattr(start, "nlp", None) or {}
        if nlp.get("layout") != coll._layout:
            raise ValueError("start: the solution comes from an NLP with another layout "
                             "(dimensions, scheme, degree or mesh)")
        clock = time.perf_counter()
        args = coll.nlp_arguments(x0)
        found = self._newton(args["p"], args["lbg"], np.array(nlp["x"], dtype=float),
                             np.array(nlp["lam_g"], dtype=float))
        if found is None:
            self.reset()  # (the last factorisation may be far from anything: the next call makes one)
            return None
        w, lam, steps = found
        res = {"x": w, "lam_x": np.zeros(w.size), "lam_g": lam, "f": self._f}  # (f at the last residual's point)
        return coll._solution(res, x0, "not run", steps, time.perf_counter() - clock, method="newton")

    def _newton(self, P, target, w, lam):
        """``(w, lam, steps)`` at the parameters ``P`` from ``(w, lam)``, or None."""
        tol, n = float(self.coll.settings.tol), self.n
        r, error = self._residual(w, P, lam, target)
        if not np.isfinite(error):
            return None
        steps = 0
        stale = not self._factorised
        certified = False  # the inertia of a factorisation of this call near the solution
        while error > tol:
            if steps >= MAX_STEPS:
                return None
            fresh = stale
            if stale:
                if not self._factorise(w, P, lam):
                    return None
                certified = error <= INERTIA_ERROR and self._inertia_ok()
            step = self._solver.solve(-r)
            w, lam = w + step[:n], lam + step[n:]
            steps += 1
            r, new_error = self._residual(w, P, lam, target)
            if not np.isfinite(new_error) or (fresh and new_error > error):
                return None
            stale = new_error > CONTRACTION * error
            error = new_error
        if not certified and not (self._factorise(w, P, lam) and self._inertia_ok()):
            return None  # (the inertia at the converged point; its factorisation the next call's tangent)
        return w, lam, steps
