"""The chained form, its Lie-group tracking error and the error system.

[NearOpt] (near-optimal tracking of (n,2) chained systems), eqs. (1)-(3), (8)-(11). The (n,m) generalisation is the same chain
repeated: ``x1' = u1`` and, for each chain ``c`` of length ``L``,
``c_k' = u1 c_{k+1}`` (k < L), ``c_L' = u_{c+1}``.

Indices in comments are the paper's (1-based); code is 0-based.
"""
from __future__ import annotations

import math

import casadi as ca

from .registry import register
from .base import build_model


def shift_matrix(L: int) -> ca.DM:
    """The L x L upper shift matrix ``A*`` (ones on the first superdiagonal)."""
    A = ca.DM.zeros(L, L)
    for i in range(L - 1):
        A[i, i + 1] = 1
    return A


def exp_shift(s, L: int):
    """``exp(s A*)``: upper-triangular Toeplitz with entries ``s^(j-i)/(j-i)!``."""
    E = ca.SX.zeros(L, L) if isinstance(s, ca.SX) else ca.DM.zeros(L, L)
    for i in range(L):
        for j in range(i, L):
            E[i, j] = s ** (j - i) / math.factorial(j - i)
    return E


def _chain_slices(chains):
    """Index slices of each chain inside the state vector (state 0 is x1)."""
    out, k = [], 1
    for L in chains:
        out.append(slice(k, k + L))
        k += L
    return out


MAX_STATES = 100
"""Most states of a chained model (the symbolic error system grows as n^2)."""


def _normalise_chains(n, chains):
    if chains is None:
        if not isinstance(n, int) or isinstance(n, bool) or not 3 <= n <= MAX_STATES:
            raise ValueError(f"model.n: expected an integer from 3 to {MAX_STATES}, got {n!r}")
        return (n - 1,)
    if len(chains) > MAX_STATES:
        raise ValueError(f"model.chains: at most {MAX_STATES} chains, got {len(chains)}")
    chains = tuple(chains)
    # a chain of length 1 is an input-driven state (z6' = v4 of [Watanabe 2009] eq. 26); at least
    # one chain must have length >= 2 (a chained form)
    if not chains or any(not isinstance(L, int) or isinstance(L, bool) or L < 1 for L in chains) \
            or max(chains) < 2:
        raise ValueError(f"model.chains: expected a list of integers >= 1, at least one >= 2, got {list(chains)!r}")
    if 1 + sum(chains) > MAX_STATES:
        raise ValueError(f"model.chains: at most {MAX_STATES} states in all, got {1 + sum(chains)}")
    return chains


# ---------------------------------------------------------------------------------------
# Lie-group structure ([NearOpt] eqs. 2-3), for a state laid out as [x1, chain_1, chain_2, ...]
# ---------------------------------------------------------------------------------------
def group_product(theta, sigma, chains):
    """``theta * sigma``: first entries add; each chain ``sigma_c + exp(sigma_1 A*) theta_c``."""
    out = [theta[0] + sigma[0]]
    for sl, L in zip(_chain_slices(chains), chains):
        out.append(sigma[sl] + ca.mtimes(exp_shift(sigma[0], L), theta[sl]))
    return ca.vertcat(*out)


def group_inverse(x, chains):
    """``x^{-1}``: ``-x1`` and ``-exp(-x1 A*) x_c`` per chain (verified form: x * x^{-1} = 0, tested)."""
    out = [-x[0]]
    for sl, L in zip(_chain_slices(chains), chains):
        out.append(-ca.mtimes(exp_shift(-x[0], L), x[sl]))
    return ca.vertcat(*out)


def group_error(x, xd, chains):
    """Tracking error ``x_e = x_d^{-1} * x`` in closed form."""
    x1e = x[0] - xd[0]
    out = [x1e]
    for sl, L in zip(_chain_slices(chains), chains):
        out.append(x[sl] - ca.mtimes(exp_shift(x1e, L), xd[sl]))
    return ca.vertcat(*out)


# ---------------------------------------------------------------------------------------
# Error-system matrices of the (n,2) chained form (eq. 3) and the split (eqs. 8-11)
# ---------------------------------------------------------------------------------------
def A_matrix(u1d, n):
    """``A(u1d)``: rows 2..n-1 carry ``u1d`` on the superdiagonal."""
    A = ca.SX.zeros(n, n)
    for i in range(1, n - 1):
        A[i, i + 1] = u1d
    return A


def B_matrix(n):
    """``B``: e1 in column 1, e_n in column 2."""
    B = ca.DM.zeros(n, 2)
    B[0, 0] = 1
    B[n - 1, 1] = 1
    return B


def C_matrix(n):
    """``C``: the output ``y_e = [x1e, x2e]``."""
    C = ca.DM.zeros(2, n)
    C[0, 0] = 1
    C[1, 1] = 1
    return C


def G_matrix(xe):
    """``G(x_e)``: column 1 is ``[0, x3e, ..., xne, 0]``, column 2 is zero."""
    n = xe.shape[0]
    G = ca.SX.zeros(n, 2)
    for i in range(1, n - 1):
        G[i, 0] = xe[i + 1]
    return G


def F_vector(x1e, u2d, n):
    """``F(x1e, u2d)``: ``F_i = -u2d x1e^(n-i-1)/(n-i)!`` for i = 2..n-1 (paper indices)."""
    F = ca.SX.zeros(n, 1)
    for i in range(2, n):  # paper index i
        F[i - 1] = -u2d * x1e ** (n - i - 1) / math.factorial(n - i)
    return F


def error_rhs_matrices(xe, v, u1d, u2d):
    """Eq. (3): ``A(u1d) x_e + [B + G(x_e)] v + F(x1e, u2d) x1e``."""
    n = xe.shape[0]
    return (ca.mtimes(A_matrix(u1d, n), xe) + ca.mtimes(B_matrix(n) + G_matrix(xe), v)
            + F_vector(xe[0], u2d, n) * xe[0])


def subsystems(n):
    """The split of eq. (8)-(11) as constant DM blocks and SX builders.

    Returns a dict with ``A1, B1, C1`` (scalars), ``Astar`` (``A2 = u1d A*``), ``B2``,
    ``C2``, and the builders ``G2(z) = A* z`` and ``F2(x1e, u2d)``.
    """
    L = n - 1
    B2 = ca.DM.zeros(L, 1)
    B2[L - 1] = 1
    C2 = ca.DM.zeros(1, L)
    C2[0] = 1
    Astar = shift_matrix(L)
    return {
        "A1": 0.0, "B1": 1.0, "C1": 1.0, "Astar": Astar, "B2": B2, "C2": C2,
        "G2": lambda z: ca.mtimes(Astar, z),
        "F2": lambda x1e, u2d: F_vector(x1e, u2d, n)[1:],
    }


def _chain_dynamics(x, u, chains):
    out = [u[0]]
    for c, (sl, L) in enumerate(zip(_chain_slices(chains), chains)):
        xc = x[sl]
        out.extend(xc[k + 1] * u[0] for k in range(L - 1))
        out.append(u[c + 1])
    return ca.vertcat(*out)


def _group_error_rhs(xe, v, ud, chains):
    """Component form of the group-error dynamics for any chains (eq. 3, chain by chain):
    ``c_k' = (u1d + v1) c_{k+1} - u_{c,d} x1e^(L-k)/(L-k)!`` (k < L, 1-based), ``c_L' = v_c``."""
    u1 = ud[0] + v[0]
    out = [v[0]]
    for c, (sl, L) in enumerate(zip(_chain_slices(chains), chains)):
        ze = xe[sl]
        for k in range(1, L):  # 1-based chain index
            out.append(u1 * ze[k] - ud[c + 1] * xe[0] ** (L - k) / math.factorial(L - k))
        out.append(v[c + 1])
    return ca.vertcat(*out)


@register("chained")
def chained(n=3, chains=None):
    """The chained form ([NearOpt] eq. 1).

    Parameters
    ----------
    n : int, default 3
        State dimension of the (n,2) chained form ``x1' = u1, x_i' = x_{i+1} u1, x_n' = u2``.
    chains : list of int, optional
        Chain lengths of the (n,m) generalisation; overrides ``n``.
        ``chains=[n-1]`` is the (n,2) form.

    Returns
    -------
    Model
        With output ``y = [x1, x2]`` (first entry of each chain) and error kinds
        ``"group"`` (``x_d^{-1} * x``, the default of the papers) and ``"conventional"``.
    """
    chains = _normalise_chains(n, chains)
    nx = 1 + sum(chains)
    m = 1 + len(chains)
    if len(chains) == 1:
        states = [f"x{i}" for i in range(1, nx + 1)]
    else:
        states = ["x1"] + [f"x{c + 2}_{k + 1}" for c, L in enumerate(chains) for k in range(L)]
    inputs = [f"u{j}" for j in range(1, m + 1)]
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", m)
    y = ca.vertcat(x[0], *[x[sl.start] for sl in _chain_slices(chains)])

    def error_builder(kind):
        te = ca.SX.sym("t")
        xe = ca.SX.sym("xe", nx)
        v = ca.SX.sym("v", m)
        xd = ca.SX.sym("xd", nx)
        ud = ca.SX.sym("ud", m)
        x = ca.SX.sym("x", nx)
        rhs = _group_error_rhs(xe, v, ud, chains)
        return (ca.Function("fe", [te, xe, v, xd, ud], [rhs], ["t", "xe", "v", "xd", "ud"], ["xedot"]),
                ca.Function("error", [x, xd], [group_error(x, xd, chains)], ["x", "xd"], ["xe"]),
                # x = x_d * x_e
                ca.Function("state", [xe, xd], [group_product(xd, xe, chains)], ["xe", "xd"], ["x"]))

    params = {"n": nx} if len(chains) == 1 else {"chains": list(chains)}
    return build_model("chained", states, inputs, params, t, x, u,
                       _chain_dynamics(x, u, chains), y=y,
                       error_kinds=("group", "conventional"), _error_builder=error_builder)


def chains_of(model):
    """Chain lengths of a chained :class:`Model`."""
    p = model.params
    return tuple(p["chains"]) if "chains" in p else (p["n"] - 1,)
