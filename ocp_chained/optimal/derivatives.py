"""The collocation NLP's derivatives assembled from its intervals' own (SX) derivatives.

CasADi differentiates the NLP's MX graph (one mapped interval Function plus the terminal
terms) as a whole; for the Jacobian of the constraints and the Hessian of the Lagrangian
that costs more than the sum of its parts. Here each part is differentiated once, in SX:

* per interval ``k``, with its variables ``z_k = (x_k0, w_k[, tf])`` (the start state is
  the previous interval's end state, or the parameter ``x0`` for ``k = 0``): the Jacobian
  of its defects and path constraints, the gradient of its cost quadrature, and the upper
  triangle of the Hessian of ``sigma q_k + lambda_k' g_k + mu_k' path_k``, each as the
  vector of its structural nonzeros, evaluated on all intervals by one ``map(N)``;
* the terminal part (final-state constraints, ``h(T, x(T))``, the terminal cost) at
  ``z_T = (x(T)[, tf])``.

The values are scattered into the global sparse matrices by one constant sparse matrix
(entries that two parts share, e.g. an interval's end state in its Hessian and in the next
one's, are summed). The three Functions have the signatures ``nlpsol`` expects for its
``grad_f``, ``jac_g`` and ``hess_lag`` options; a fourth, ``kkt_residual``, gives the
gradient of the Lagrangian ``sigma f + lambda' g``, ``g`` and ``f`` in one evaluation
(Newton continuation, :mod:`ocp_chained.optimal.continuation`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["assembled_derivatives"]


class _Scatter:
    """Triplets ``(row, col, value index)`` -> one sparse MX from a vector of values."""

    def __init__(self, nrow, ncol):
        self.nrow, self.ncol = nrow, ncol
        self.rows, self.cols, self.vals = [], [], []

    def add(self, rows, cols, vals):
        keep = (rows >= 0) & (cols >= 0)
        self.rows.append(rows[keep])
        self.cols.append(cols[keep])
        self.vals.append(vals[keep])

    def matrix(self, values, n_values, upper=False, dense=False):
        rows, cols, vals = (np.concatenate(a) if a else np.zeros(0, int) for a in (self.rows, self.cols, self.vals))
        if upper:
            rows, cols = np.minimum(rows, cols), np.maximum(rows, cols)
        key = cols * self.nrow + rows  # column-major: the order of a sparsity's nonzeros
        unique, first, where = np.unique(key, return_index=True, return_inverse=True)
        r, c = unique % self.nrow, unique // self.nrow
        colind = np.searchsorted(c, np.arange(self.ncol + 1))  # compressed columns
        sp = ca.Sparsity(self.nrow, self.ncol, colind.tolist(), r.tolist())
        if unique.size == key.size:  # no entry shared by two parts: a reordering of the values
            nz = values[vals[first].tolist()]
        else:  # shared entries summed: one constant sparse matrix times the values
            nz = ca.mtimes(ca.DM.triplet(where.tolist(), vals.tolist(), [1.0] * len(vals), len(unique), n_values),
                           values)
        out = ca.MX(sp, nz)
        return ca.densify(out) if dense else out


def _nonzeros(M):
    """The structural nonzeros of an SX matrix as a column, with their (row, col)."""
    sp = M.sparsity()
    rows, cols = np.array(sp.get_triplet()[0], int), np.array(sp.get_triplet()[1], int)
    return ca.vertcat(*M.nonzeros()) if M.nnz() else ca.SX(0, 1), rows, cols


def _local_parts(coll):
    """The mesh-independent part: SX derivatives of one interval and of the terminal part,
    with the (row, col) of their nonzeros in local numbering."""
    p, nw, ng, npi, nh = coll.problem, coll._nw, coll._ng, coll._npath * coll.scheme.degree, coll._nh
    fixed = np.flatnonzero(coll._fixed)
    free, nx, d = p.free_time, p.nx, coll.scheme.degree
    F = coll._interval_function()
    xs, w, tf = ca.SX.sym("xs", nx), ca.SX.sym("w", nw), ca.SX.sym("tf")
    sk, dsk, xd = ca.SX.sym("s"), ca.SX.sym("ds"), ca.SX.sym("xd", p.nxd * d)
    span = tf - p.t0
    g, q, path = F(xs, w, p.t0 + span * sk, span * dsk, xd)
    z = ca.vertcat(xs, w, tf) if free else ca.vertcat(xs, w)
    lam, mu, sigma = ca.SX.sym("lam", ng), ca.SX.sym("mu", npi), ca.SX.sym("sigma")
    jac_nz, jr, jc = _nonzeros(ca.jacobian(ca.vertcat(g, path), z))
    grad_nz, gr, _ = _nonzeros(ca.gradient(q, z))
    lagrangian = sigma * q + ca.dot(lam, g) + ca.dot(mu, path)
    hess_nz, hr, hc = _nonzeros(ca.triu(ca.hessian(lagrangian, z)[0]))
    lgrad_nz, lr, _ = _nonzeros(ca.gradient(lagrangian, z))
    args = [xs, w, tf, sk, dsk, xd]
    xT, nu = ca.SX.sym("xT", nx), ca.SX.sym("nu", nh)
    phi = coll._terminal_cost(tf, xT)
    phi = ca.SX(phi) if not isinstance(phi, ca.SX) else phi
    hT = p.terminal_constraints(tf, xT) if nh else ca.SX(0, 1)
    zT = ca.vertcat(xT, tf) if free else xT
    tjac_nz, tjr, tjc = _nonzeros(ca.jacobian(ca.vertcat(xT[fixed.tolist()] if fixed.size else ca.SX(0, 1), hT), zT))
    tgrad_nz, tgr, _ = _nonzeros(ca.gradient(phi, zT))
    thess_nz, thr, thc = _nonzeros(ca.triu(ca.hessian(sigma * phi + ca.dot(nu, hT), zT)[0]))
    # the terminal Lagrangian's gradient: multipliers of the fixed final states and of h
    tmult = ca.SX.sym("tmult", fixed.size + nh)
    tlgrad_nz, tlr, _ = _nonzeros(ca.gradient(
        sigma * phi + ca.dot(tmult, ca.vertcat(xT[fixed.tolist()] if fixed.size else ca.SX(0, 1), hT)), zT))
    return {"first": ca.Function("interval_first_derivatives", args, [jac_nz, grad_nz]),
            "second": ca.Function("interval_hessian", args + [sigma, lam, mu], [hess_nz]),
            "terminal_first": ca.Function("terminal_first_derivatives", [xT, tf], [tjac_nz, tgrad_nz]),
            "terminal_second": ca.Function("terminal_hessian", [xT, tf, sigma, nu], [thess_nz]),
            "residual": ca.Function("interval_kkt_residual", args + [sigma, lam, mu], [lgrad_nz, g, path, q]),
            "terminal_residual": ca.Function("terminal_kkt_residual", [xT, tf, sigma, tmult], [tlgrad_nz, phi]),
            "jac": (jr, jc), "grad": gr, "hess": (hr, hc), "tjac": (tjr, tjc), "tgrad": tgr, "thess": (thr, thc),
            "lgrad": lr, "tlgrad": tlr}


def assembled_derivatives(coll, graph):
    """``{"grad_f", "jac_g", "hess_lag", "kkt_residual"}`` Functions of the NLP of ``coll``.

    Parameters
    ----------
    coll : Collocation
        Being built: its problem, scheme, mesh and layout.
    graph : dict
        The NLP's MX graph pieces (``x``, ``p``, ``f``, ``g``, ``W``, ``XS``, ``XD``,
        ``tf``, ``XT``) from :meth:`Collocation._build_nlp`.
    """
    p, N, nw = coll.problem, coll.N, coll._nw
    free = p.free_time
    end = np.array(coll._end_rows(), int)
    fixed = np.flatnonzero(coll._fixed)
    ng, npi, nh, nfix = coll._ng, coll._npath * coll.scheme.degree, coll._nh, fixed.size
    nV = nw * N + (1 if free else 0)
    nG = ng * N + nfix + nh + npi * N
    path0 = ng * N + nfix + nh
    itf = nV - 1
    local = coll.problem_part("derivatives", lambda: _local_parts(coll))
    (jr, jc), gr, (hr, hc) = local["jac"], local["grad"], local["hess"]
    (tjr, tjc), tgr, (thr, thc) = local["tjac"], local["tgrad"], local["thess"]

    # local variable -> global column, per interval (-1: the parameter x0 of interval 0)
    k = np.arange(N)[:, None]
    cols_xs = np.where(k > 0, (k - 1) * nw + end[None, :], -1)
    cols = np.hstack([cols_xs, k * nw + np.arange(nw)[None, :]] + ([np.full((N, 1), itf)] if free else []))
    rows = np.where(np.arange(ng + npi)[None, :] < ng, k * ng + np.arange(ng + npi)[None, :],
                    path0 + k * npi + np.arange(ng + npi)[None, :] - ng)
    colT = np.concatenate([(N - 1) * nw + end] + ([np.array([itf])] if free else []))
    rowT = ng * N + np.arange(nfix + nh)

    # -- the NLP's symbols ---------------------------------------------------------------
    V, P = graph["x"], graph["p"]
    sigma_in, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", nG)
    LAM = ca.reshape(lam_g[:ng * N], ng, N)
    MU = ca.reshape(lam_g[path0:path0 + npi * N], npi, N) if npi else ca.MX(0, N)
    NU = lam_g[ng * N + nfix:ng * N + nfix + nh]
    TF = graph["tf"] if free else p.tf
    s = coll._s
    at = [graph["XS"], graph["W"], TF, ca.DM(s[:-1]).T, ca.DM(np.diff(s)).T, graph["XD"]]
    J_all, G_all = local["first"].map(N)(*at)
    H_all = local["second"].map(N)(*at, sigma_in, LAM, MU)
    tJ, tG = local["terminal_first"](graph["XT"], TF)
    tH = local["terminal_second"](graph["XT"], TF, sigma_in, NU)

    def scatter(nrow, ncol, local_rc, terminal_rc, values, upper=False, dense=False):
        """One sparse matrix from the intervals' nonzeros (``(N, nloc)`` rows and columns),
        then the terminal part's, in the order of ``values``."""
        (r, c), (tr, tc) = local_rc, terminal_rc
        n_local = r.size
        S = _Scatter(nrow, ncol)
        S.add(r.ravel(), c.ravel(), np.arange(n_local))
        S.add(tr, tc, n_local + np.arange(tr.size))
        return S.matrix(values, n_local + tr.size, upper=upper, dense=dense)

    # global (row, col) of every interval's nonzeros: rows[k, local row], cols[k, local col]
    jac = scatter(nG, nV, (rows[:, jr], cols[:, jc]), (rowT[tjr], colT[tjc]),
                  ca.vertcat(ca.vec(J_all), tJ))
    grad = scatter(nV, 1, (cols[:, gr], np.zeros((N, gr.size), int)), (colT[tgr], np.zeros(tgr.size, int)),
                   ca.vertcat(ca.vec(G_all), tG), dense=True)
    hess = scatter(nV, nV, (cols[:, hr], cols[:, hc]), (colT[thr], colT[thc]),
                   ca.vertcat(ca.vec(H_all), tH), upper=True)
    # the KKT residual (gradient of the Lagrangian, constraints) for Newton continuation
    lr, tlr = local["lgrad"], local["tlgrad"]
    L_all, Gk, PATHk, Qk = local["residual"].map(N)(*at, sigma_in, LAM, MU)
    tL, tPhi = local["terminal_residual"](graph["XT"], TF, sigma_in, lam_g[ng * N:ng * N + nfix + nh])
    grad_lag = scatter(nV, 1, (cols[:, lr], np.zeros((N, lr.size), int)), (colT[tlr], np.zeros(tlr.size, int)),
                       ca.vertcat(ca.vec(L_all), tL), dense=True)
    g = ca.vertcat(ca.vec(Gk), graph["g_terminal"], ca.vec(PATHk) if npi else ca.MX(0, 1))
    return {
        "grad_f": ca.Function("nlp_grad_f", [V, P], [graph["f"], grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [V, P], [graph["g"], jac], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [V, P, sigma_in, lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        "kkt_residual": ca.Function("nlp_kkt_residual", [V, P, sigma_in, lam_g], [grad_lag, g, ca.sum2(Qk) + tPhi],
                                    ["x", "p", "lam_f", "lam_g"], ["grad_lag_x", "g", "f"]),
    }
