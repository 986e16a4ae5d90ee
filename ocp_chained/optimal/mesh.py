"""Mesh error estimate and adaptive mesh refinement of a collocation solution.

Error estimate (per interval)
-----------------------------
On interval ``k`` the solution is the state polynomial ``X(s)`` (degree ``d``, through
the interval start and the ``d`` collocation points) and the control polynomial ``U(s)``
(degree ``d - 1``, through the collocation points), ``s in [0, 1]``. The estimate compares
``X`` with the state obtained by *integrating the dynamics along the solution*,

    X~(s) = X(0) + h ∫_0^s f(t_k + h r, X(r), U(r)) dr,

at ``Q = d + 3`` Gauss-Legendre points and at the interval end, the integral taken by the
interpolatory quadrature on those ``Q`` points (exact for polynomials of degree
``Q - 1 = d + 2``, one more than the collocation itself). This is the estimate of the hp
methods of GPOPS-II (Patterson and Rao, ACM TOMS 41(1), 2014): the collocation equations hold
only at the ``d`` points, so a mesh that is too coarse for the solution shows up as a
difference between ``X`` and ``X~`` in between them. The error of interval ``k`` is::

    e_k = max_i max_s |X~_i(s) - X_i(s)| / (1 + max_t |x_i(t)|),

relative to the size of each state component over the whole solution, and the mesh error
estimate of a solution is ``max_k e_k``. It bounds the error of the state *between* the
collocation points (the polynomial's stage accuracy, order ``d + 1``), so it is a
conservative measure of the superconvergent mesh-point states and of the cost.

Refinement (h-method)
---------------------
An interval with ``e_k > tol`` is split into ``ceil((e_k / tol)^(1/(d+1)))`` equal parts
(the error of a degree-``d`` interpolant scales as ``h^(d+1)``), at least 2 and at most
:data:`MAX_SPLIT`; two neighbours that are both far below the tolerance
(``2^(d+1) max(e_a, e_b) < tol / 100``) are merged. Each round is solved from the previous
round's solution (interpolated), and the history goes into ``solution.json``.
"""
from __future__ import annotations

import functools
import math

import casadi as ca
import numpy as np

from ..fastcall import FastFunction

__all__ = ["MeshErrorEstimator", "refine_mesh", "lagrange_basis", "MAX_SPLIT"]

MAX_SPLIT = 10
"""Most parts one interval is split into in one refinement round."""

_MAPPED_SIZES = 8
"""Mesh sizes whose mapped estimate one :class:`MeshErrorEstimator` keeps (oldest dropped)."""


def lagrange_basis(nodes, r):
    """The Lagrange basis polynomial of ``nodes`` that is 1 at ``nodes[r]``."""
    p = np.poly1d([1.0])
    for s, node in enumerate(nodes):
        if s != r:
            p *= np.poly1d([1.0, -node]) / (nodes[r] - node)
    return p


class MeshErrorEstimator:
    """The per-interval error estimate of one collocation scheme (SX Function, built once;
    its map over each mesh size is called through a buffer, so one instance is not
    thread-safe).

    Parameters
    ----------
    problem : Problem
    scheme : CollocationScheme
    """

    def __init__(self, problem, scheme):
        d, nx, nu, nxd = scheme.degree, problem.nx, problem.nu, problem.nxd
        q = d + 3
        sig, Xs, Us, Xc, A = _matrices(scheme.name, d)
        self.sample = sig
        X = ca.SX.sym("X", nx, d + 1)
        U = ca.SX.sym("U", nu, d)
        tk, h = ca.SX.sym("tk"), ca.SX.sym("h")
        xd = ca.SX.sym("xd", nxd, q)
        xs, us = ca.mtimes(X, ca.DM(Xs)), ca.mtimes(U, ca.DM(Us))
        F = ca.horzcat(*[problem.dynamics(tk + h * sig[m], xs[:, m], us[:, m], xd[:, m]) for m in range(q)])
        integrated = ca.repmat(X[:, 0], 1, q + 1) + h * ca.mtimes(F, ca.DM(A.T))
        gap = ca.fabs(integrated - ca.mtimes(X, ca.DM(Xc)))
        err = ca.vertcat(*[ca.mmax(gap[i, :]) for i in range(nx)])
        self._fn = ca.Function("mesh_error", [X, U, tk, h, xd], [err], ["X", "U", "tk", "h", "xd"], ["e"])
        self._problem = problem
        self._q = q
        self._mapped = {}  # number of intervals -> the map over them, through a buffer

    def sample_times(self, mesh):
        """Times at which the estimate evaluates the dynamics, shape ``(N, Q)``."""
        return mesh[:-1, None] + np.diff(mesh)[:, None] * self.sample[None, :]

    def __call__(self, mesh, x_start, xc, uc, x_scale):
        """Per-interval relative errors.

        Parameters
        ----------
        mesh : ndarray, shape (N+1,)
            Interval boundaries in time.
        x_start : ndarray, shape (N, nx)
            State at each interval's start.
        xc, uc : ndarray, shape (N, d, nx) / (N, d, nu)
            States and controls at the collocation points.
        x_scale : ndarray, shape (nx,)
            ``max_t |x_i(t)|`` of the solution.

        Returns
        -------
        ndarray, shape (N,)
            ``e_k`` of the module docstring.
        """
        p = self._problem
        N, d, nx = xc.shape
        X = np.concatenate([x_start[:, None, :], xc], axis=1)          # (N, d+1, nx)
        Xcols = X.transpose(2, 1, 0).reshape(nx, (d + 1) * N, order="F")
        Ucols = uc.transpose(2, 1, 0).reshape(p.nu, d * N, order="F")
        if p.uses_reference_state:
            xd = p.reference_state(self.sample_times(mesh).ravel())    # (N*Q, nxd)
            XD = xd.T.reshape(p.nxd, self._q * N, order="F")
        else:
            XD = np.zeros((p.nxd, self._q * N))
        if N not in self._mapped:
            if len(self._mapped) >= _MAPPED_SIZES:  # (mesh refinement visits many sizes)
                self._mapped.pop(next(iter(self._mapped)))
            self._mapped[N] = FastFunction(self._fn.map(N))
        E = self._mapped[N](Xcols, Ucols, mesh[:-1], np.diff(mesh), XD)[0]
        return np.max(E / (1.0 + np.asarray(x_scale))[:, None], axis=0)


@functools.lru_cache(maxsize=32)
def _matrices(name, degree):
    """Sample points and basis matrices of the estimate for one scheme (pure, cached)."""
    d = degree
    q = d + 3
    tau = np.append(0.0, np.array(ca.collocation_points(d, name)))
    sig = 0.5 * (np.polynomial.legendre.leggauss(q)[0] + 1.0)
    check = np.append(sig, 1.0)
    Xs = _basis(tau, sig)                      # (d+1, q): state basis at the samples
    Us = _basis(tau[1:], sig)                  # (d, q): control basis at the samples
    Xc = _basis(tau, check)                    # (d+1, q+1)
    A = _basis(sig, check, integrate=True).T   # (q+1, q): ∫_0^s of the sample basis
    return sig, Xs, Us, Xc, A


def _basis(nodes, points, integrate=False):
    """Lagrange basis of ``nodes`` at ``points`` (rows: basis index), or its integral from 0.

    Values by the product formula (stable for every degree used here); integrals by
    Gauss-Legendre quadrature on ``[0, s]``, exact for the basis polynomials.
    """
    nodes, points = np.asarray(nodes, float), np.asarray(points, float)
    if integrate:
        g, w = np.polynomial.legendre.leggauss(nodes.size)
        out = np.zeros((nodes.size, points.size))
        for i, s in enumerate(points):
            out[:, i] = _basis(nodes, 0.5 * s * (g + 1.0)) @ (0.5 * s * w)
        return out
    diff = points[None, :] - nodes[:, None]                      # (n, m)
    denom = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(denom, 1.0)
    out = np.ones((nodes.size, points.size))
    for r in range(nodes.size):
        for k in range(nodes.size):
            if k != r:
                out[r] *= diff[k] / denom[r, k]
    return out


def refine_mesh(mesh, errors, tol, degree, max_intervals):
    """The next mesh of an h-refinement round (module docstring).

    Parameters
    ----------
    mesh : ndarray, shape (N+1,)
    errors : ndarray, shape (N,)
    tol : float
    degree : int
    max_intervals : int

    Returns
    -------
    ndarray or None
        The refined mesh, or ``None`` when it would exceed ``max_intervals``.
    """
    mesh, errors = np.asarray(mesh, float), np.asarray(errors, float)
    pieces = []
    k, N = 0, errors.size
    merge_level = tol / (100.0 * 2 ** (degree + 1))
    while k < N:
        e = errors[k]
        if e > tol:
            parts = min(MAX_SPLIT, max(2, math.ceil((e / tol) ** (1.0 / (degree + 1)))))
            pieces.append(np.linspace(mesh[k], mesh[k + 1], parts + 1)[:-1])
            k += 1
        elif k + 1 < N and e < merge_level and errors[k + 1] < merge_level:
            pieces.append(mesh[k:k + 1])
            k += 2
        else:
            pieces.append(mesh[k:k + 1])
            k += 1
    new = np.concatenate(pieces + [mesh[-1:]])
    return None if new.size - 1 > max_intervals else new
