"""Gramians and UCC/UCO reports of linear time-varying systems.

[NearOpt] (near-optimal tracking of (n,2) chained systems), eqs. 12-16 and Def. 1, on the
systems of :mod:`ocp_chained.ltv` (the nominal subsystem of eq. 11 with its closed-form
transition matrix, or any LTV system):

* the controllability Gramian (eq. 12) ``W_c(t, t+d) = int_t^{t+d} Phi(t,s) B B' Phi(t,s)' ds``
  and the observability Gramian (eq. 16) ``W_o(t, t+d) = int_t^{t+d} Phi(s,t)' C' C Phi(s,t) ds``
  by adaptive composite Gauss-Legendre quadrature;
* a uniform-complete-controllability / observability report over a horizon (Def. 1, tested numerically):
  ``lambda_min``, ``lambda_max`` of the Gramian against the window start, their extremes,
  ``max ||Phi(t, t+d)||`` and a verdict that includes a trend test (see :func:`gramian_report`).

The nominal system of a :class:`~ocp_chained.problem.Problem` is
:func:`ocp_chained.ltv.nominal_system`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .arguments import as_choice, as_floats, as_int, as_number
from .ltv import LTVSystem, gauss_legendre, nominal_system

__all__ = ["gramian", "GramianReport", "gramian_report", "ucc_report", "uco_report", "ucc_for_report"]

_EPS = np.finfo(float).eps
_QUAD_CHUNK = 1 << 18  # quadrature nodes evaluated per batch (memory bound)


# ---------------------------------------------------------------------------------------
# Gramians
# ---------------------------------------------------------------------------------------
_KINDS = ("controllability", "observability")


def _kernel(system, kind):
    if kind not in _KINDS:
        raise ValueError(f"kind: expected one of {list(_KINDS)}, got {kind!r}")
    return system.controllability_kernel if kind == "controllability" else system.observability_kernel


def _composite(kernel, t, window, panels, x, w):
    """Composite Gauss-Legendre ``int_t^{t+window} g g^T`` with ``g = kernel(t, s)``."""
    per = panels * x.size
    s = (t[:, None] + window * ((np.arange(panels)[:, None] + x) / panels).ravel()).ravel()
    tt = np.repeat(t, per)
    wts = np.tile(np.tile(w, panels) * (window / panels), t.size)
    parts = []
    step = max(per, (_QUAD_CHUNK // per) * per)
    for a in range(0, s.size, step):
        g = kernel(tt[a:a + step], s[a:a + step])
        # nodes on the last, contiguous axis, so that numpy sums them pairwise
        G = np.ascontiguousarray(np.einsum("k,kir,kjr->ijk", wts[a:a + step], g, g))
        G = G.reshape(G.shape[0], G.shape[1], -1, per).sum(axis=-1)
        parts.append(np.moveaxis(G, -1, 0))
    out = np.concatenate(parts)
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def gramian(system, t, window, kind="controllability", *, rtol=1e-8, nodes=16, panel=1.0,
            max_panels=1 << 17):
    """Controllability (eq. 12) or observability (eq. 16) Gramian over ``[t, t + window]``.

    Parameters
    ----------
    system : LTVSystem
    t : float or array_like
        Window starts.
    window : float
        The window length ``delta > 0``.
    kind : {"controllability", "observability"}
    rtol : float, default 1e-8
        Each window's panel count is doubled until two successive composite
        Gauss-Legendre results differ by at most ``rtol * lambda_min(W) + 64 eps ||W||``
        (spectral norm), so that even ``lambda_min`` is accurate.
    nodes : int, default 16
        Gauss-Legendre nodes per panel.
    panel : float, default 1.0
        Initial panel width.
    max_panels : int
        Limit of the doubling; exceeding it raises ``RuntimeError``.

    Returns
    -------
    ndarray, shape (N, n, n)
    """
    if not window > 0:
        raise ValueError(f"window: expected a positive length, got {window!r}")
    t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
    kernel = _kernel(system, kind)
    x, w = gauss_legendre(nodes)
    panels = max(2, math.ceil(window / panel))
    W = _composite(kernel, t, window, panels, x, w)
    active = np.arange(t.size)
    while active.size:
        panels *= 2
        if panels > max_panels:
            raise RuntimeError(f"gramian: no convergence with {max_panels} panels for window "
                               f"starts {t[active][:5]} (window = {window:g})")
        Wn = _composite(kernel, t[active], window, panels, x, w)
        lam = np.linalg.eigvalsh(Wn)
        err = np.abs(np.linalg.eigvalsh(Wn - W[active])).max(axis=1)
        scale = np.abs(lam).max(axis=1)
        done = err <= rtol * np.clip(lam[:, 0], 0.0, None) + 64 * _EPS * scale
        W[active] = Wn
        active = active[~done]
    return W


# ---------------------------------------------------------------------------------------
# UCC / UCO report
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GramianReport:
    """Uniform complete controllability / observability over a horizon ([NearOpt] Def. 1).

    Attributes
    ----------
    kind : str
        ``"controllability"`` (UCC, eq. 12) or ``"observability"`` (UCO, eq. 16).
    window : float
        ``delta``.
    t : ndarray
        Window starts.
    lambda_min, lambda_max : ndarray
        Extreme eigenvalues of the Gramian over ``[t, t + delta]``.
    lambda_min_min : float
        ``a1 = min_t lambda_min`` (refined between grid points when asked).
    t_lambda_min : float
        Where it is attained.
    lambda_max_max : float
        ``a2 = max_t lambda_max``.
    phi_norm_max : float
        ``a3 = max_t ||Phi(t, t + delta)||_2``.
    block_t : ndarray
        Start times of the trend-test blocks.
    block_minima : ndarray
        ``min lambda_min`` over each block.
    trend_decay : float
        ``block_minima[-1] / block_minima[K//2 - 1]``: the factor by which the block
        minimum fell over the second half of the horizon.
    trend : bool
        Whether a downward trend was found (see :func:`gramian_report`).
    trend_start : float or None
        Start of the last run of blocks in which ``lambda_min`` kept falling
        (where uniformity is lost), ``None`` without a trend.
    verdict : str
        ``"uniform"`` or ``"not uniform"``.
    """

    kind: str
    window: float
    t: np.ndarray
    lambda_min: np.ndarray
    lambda_max: np.ndarray
    lambda_min_min: float
    t_lambda_min: float
    lambda_max_max: float
    phi_norm_max: float
    block_t: np.ndarray
    block_minima: np.ndarray
    trend_decay: float
    trend: bool
    trend_start: float | None
    verdict: str

    def summary(self):
        """One line: the extremes, the trend and the verdict."""
        tag = "UCC" if self.kind == "controllability" else "UCO"
        trend = (f"downward trend from t = {self.trend_start:g} (decay {self.trend_decay:.3g})"
                 if self.trend else f"no downward trend (decay {self.trend_decay:.3g})")
        return (f"{tag}, window {self.window:g} on [{self.t[0]:g}, {self.t[-1]:g}]: "
                f"min lambda_min = {self.lambda_min_min:.4g} at t = {self.t_lambda_min:.4g}, "
                f"max lambda_max = {self.lambda_max_max:.4g}, max ||Phi|| = {self.phi_norm_max:.4g}; "
                f"{trend}: {self.verdict}")


def _trend(t, lam, n_blocks, trend_ratio):
    """Block-minimum trend test (see :func:`gramian_report`)."""
    blocks = np.array_split(np.arange(t.size), n_blocks)
    minima = np.array([lam[b].min() for b in blocks])
    starts = np.array([t[b[0]] for b in blocks])
    half = n_blocks // 2
    falling = minima[1:] < minima[:-1]           # block k sets a new low against block k-1
    decay = minima[-1] / minima[half - 1] if minima[half - 1] > 0 else 0.0
    trend = bool(np.all(falling[half - 1:]) and decay < trend_ratio)
    start = None
    if trend:
        k = n_blocks - 1
        while k > 0 and falling[k - 1]:
            k -= 1
        start = float(starts[k])
    return starts, minima, float(decay), trend, start


def gramian_report(system, window, t, *, kind="controllability", refine=True, tol=1e-12,
                   n_blocks=8, trend_ratio=0.5, rtol=1e-8):
    """UCC / UCO report of an LTV system over window starts ``t`` ([NearOpt] Def. 1).

    Parameters
    ----------
    system : LTVSystem
        Its span must contain ``[t[0], t[-1] + window]``.
    window : float
        ``delta > 0``.
    t : array_like
        Increasing window starts (at least ``2 n_blocks`` of them).
    kind : {"controllability", "observability"}
    refine : bool, default True
        Refine ``min lambda_min`` between the neighbours of the grid minimum (bounded
        Brent search) when that minimum is interior; a minimum at the first or last
        window start is a boundary value of the horizon and is kept.
    tol : float, default 1e-12
        ``a1`` must exceed ``tol * a2``: below that the Gramian is singular in double
        precision.
    n_blocks : int, default 8
        Blocks of the trend test (even, >= 2).
    trend_ratio : float, default 0.5
        Threshold of the trend test.
    rtol : float
        Quadrature tolerance, see :func:`gramian`.

    Returns
    -------
    GramianReport

    Notes
    -----
    Trend test ("no downward trend as t grows": uniformity in Def. 1 over a finite horizon). The window starts are
    split into ``n_blocks`` equal consecutive blocks and ``m_k = min lambda_min`` is taken
    on each. A downward trend is declared when (i) every block of the second half sets a
    new low against the block before it (``m_k < m_{k-1}`` for ``k >= K/2``), and (ii) the
    minimum fell by more than ``trend_ratio`` over the second half
    (``m_K / m_{K/2} < trend_ratio``). (i) separates a sustained decay from isolated dips
    (a periodic ``u1d`` passing slowly through zero gives dips that recover); (ii)
    ignores a levelling-off plateau. The verdict is ``"uniform"`` when ``a1 > tol * a2``
    and there is no downward trend; a finite horizon can only support, not prove,
    uniformity.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
    if n_blocks < 2 or n_blocks % 2:
        raise ValueError(f"n_blocks: expected an even integer >= 2, got {n_blocks!r}")
    if t.size < 2 * n_blocks or np.any(np.diff(t) <= 0):
        raise ValueError(f"t: expected at least {2 * n_blocks} increasing window starts")
    W = gramian(system, t, window, kind, rtol=rtol)
    lam = np.linalg.eigvalsh(W)
    lmin, lmax = lam[:, 0], lam[:, -1]
    i = int(np.argmin(lmin))
    a1, t_a1 = float(lmin[i]), float(t[i])
    if refine and 0 < i < t.size - 1:
        lo, hi = t[i - 1], t[i + 1]
        from scipy.optimize import minimize_scalar

        res = minimize_scalar(
            lambda s: np.linalg.eigvalsh(gramian(system, s, window, kind, rtol=rtol))[0, 0],
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-4 * (hi - lo)})
        if res.fun < a1:
            a1, t_a1 = float(res.fun), float(res.x)
    a2 = float(lmax.max())
    phi = float(np.linalg.norm(system.transition(t, t + window), ord=2, axis=(1, 2)).max())
    starts, minima, decay, trend, start = _trend(t, lmin, n_blocks, trend_ratio)
    uniform = a1 > tol * a2 and not trend
    return GramianReport(kind, float(window), t, lmin, lmax, a1, t_a1, a2, phi, starts, minima,
                         decay, trend, start, "uniform" if uniform else "not uniform")


def _report(source, window, kind, t, num, nominal, options):
    from .problem import Problem

    window = as_number(window, "window", positive=True)
    t = as_floats(t, "t", optional=True)
    if t is not None and not np.all(np.isfinite(t)):
        raise ValueError("t: expected finite window starts")
    num = as_int(num, "num", lo=2)
    as_choice(nominal, "nominal", ("auto", "split", "jacobian"))
    if isinstance(source, Problem):
        if t is None:
            t = np.linspace(source.t0, source.tf, num)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        system = nominal_system(source, (float(t.min()), float(t.max()) + window), nominal)
    elif isinstance(source, LTVSystem):
        system = source
        if t is None:
            if system.span is None:
                raise ValueError("t: give the window starts (the system has no span)")
            t = np.linspace(system.span[0], system.span[1] - window, num)
    else:
        raise TypeError(f"source: expected a Problem or an LTVSystem, got {type(source).__name__}")
    return gramian_report(system, window, t, kind=kind, **options)


def ucc_report(source, window, *, t=None, num=401, nominal="auto", **options):
    """Uniform complete controllability report ([NearOpt] Def. 1).

    Parameters
    ----------
    source : Problem or LTVSystem
        For a problem, its nominal system (:func:`nominal_system`; for the chained
        Lie-group error this is the (eq. 11) subsystem).
    window : float
        ``delta``.
    t : array_like, optional
        Window starts; default ``num`` points on ``[t0, tf]`` for a problem, on
        ``[span[0], span[1] - window]`` for a system.
    num : int, default 401
    nominal : {"auto", "split", "jacobian"}
        For a problem, see :func:`nominal_system`.
    **options
        Passed to :func:`gramian_report` (``refine``, ``tol``, ``n_blocks``,
        ``trend_ratio``, ``rtol``).

    Returns
    -------
    GramianReport

    Raises
    ------
    TypeError, ValueError
        For a bad argument, naming it (``source``, ``window``, ``t``, ``num``, ``nominal``, ...).
    """
    return _report(source, window, "controllability", t, num, nominal, options)


def ucc_for_report(problem):
    """The UCC report a comparison page shows: :func:`ucc_report` of ``problem`` with the
    window 20 or a third of the horizon, whichever is shorter, on 201 window starts."""
    window = min(20.0, (problem.tf - problem.t0) / 3)
    return ucc_report(problem, window=window, num=201)


def uco_report(source, window, *, t=None, num=401, nominal="auto", **options):
    """Uniform complete observability report (Def. 4, eq. 16); as :func:`ucc_report`."""
    return _report(source, window, "observability", t, num, nominal, options)
