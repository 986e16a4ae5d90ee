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
``grad_f``, ``jac_g`` and ``hess_lag`` options; :func:`assembled_kkt_residual`, built
only where it is used, gives the gradient of the Lagrangian ``sigma f + lambda' g``, ``g``
and ``f`` in one evaluation (Newton continuation, :mod:`ocp_chained.optimal.continuation`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["assembled_derivatives", "assembled_kkt_residual"]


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


def _symbols(coll):
    """SX symbols of one interval (``args``: start state, its variables, final time, the
    normalised interval start and length, reference samples; ``z`` its NLP variables) and of
    the terminal part, with the interval's and the terminal expressions."""
    p, nw, ng, npi, nh = coll.problem, coll._nw, coll._ng, coll._npath * coll.scheme.degree, coll._nh
    free, nx, d = p.free_time, p.nx, coll.scheme.degree
    fixed = np.flatnonzero(coll._fixed)
    xs, w, tf = ca.SX.sym("xs", nx), ca.SX.sym("w", nw), ca.SX.sym("tf")
    sk, dsk, xd = ca.SX.sym("s"), ca.SX.sym("ds"), ca.SX.sym("xd", p.nxd * d)
    span = tf - p.t0
    g, q, path = coll._interval_function()(xs, w, p.t0 + span * sk, span * dsk, xd)
    xT = ca.SX.sym("xT", nx)
    phi = coll._terminal_cost(tf, xT)
    hT = p.terminal_constraints(tf, xT) if nh else ca.SX(0, 1)
    return {"args": [xs, w, tf, sk, dsk, xd], "z": ca.vertcat(xs, w, tf) if free else ca.vertcat(xs, w),
            "g": g, "q": q, "path": path, "lam": ca.SX.sym("lam", ng), "mu": ca.SX.sym("mu", npi),
            "sigma": ca.SX.sym("sigma"), "xT": xT, "tf": tf, "zT": ca.vertcat(xT, tf) if free else xT,
            "phi": ca.SX(phi) if not isinstance(phi, ca.SX) else phi, "hT": hT,
            "fixed_T": xT[fixed.tolist()] if fixed.size else ca.SX(0, 1), "nh": nh, "nfix": fixed.size}


def _local_parts(coll):
    """The mesh-independent part: SX derivatives of one interval and of the terminal part,
    with the (row, col) of their nonzeros in local numbering."""
    S = _symbols(coll)
    z, g, q, path, sigma, lam, mu = (S[k] for k in ("z", "g", "q", "path", "sigma", "lam", "mu"))
    jac_nz, jr, jc = _nonzeros(ca.jacobian(ca.vertcat(g, path), z))
    grad_nz, gr, _ = _nonzeros(ca.gradient(q, z))
    hess_nz, hr, hc = _nonzeros(ca.triu(ca.hessian(sigma * q + ca.dot(lam, g) + ca.dot(mu, path), z)[0]))
    xT, tf, zT, phi, hT = (S[k] for k in ("xT", "tf", "zT", "phi", "hT"))
    nu = ca.SX.sym("nu", S["nh"])
    tjac_nz, tjr, tjc = _nonzeros(ca.jacobian(ca.vertcat(S["fixed_T"], hT), zT))
    tgrad_nz, tgr, _ = _nonzeros(ca.gradient(phi, zT))
    thess_nz, thr, thc = _nonzeros(ca.triu(ca.hessian(sigma * phi + ca.dot(nu, hT), zT)[0]))
    args = S["args"]
    return {"first": ca.Function("interval_first_derivatives", args, [jac_nz, grad_nz]),
            "second": ca.Function("interval_hessian", args + [sigma, lam, mu], [hess_nz]),
            "terminal_first": ca.Function("terminal_first_derivatives", [xT, tf], [tjac_nz, tgrad_nz]),
            "terminal_second": ca.Function("terminal_hessian", [xT, tf, sigma, nu], [thess_nz]),
            "jac": (jr, jc), "grad": gr, "hess": (hr, hc), "tjac": (tjr, tjc), "tgrad": tgr, "thess": (thr, thc)}


def _local_residual_parts(coll):
    """The mesh-independent part of the KKT residual: per interval the gradient of its
    Lagrangian ``sigma q + lam'g + mu'path`` (with ``g``, ``path``, ``q``), at the end the
    gradient of ``sigma phi + eta'(fixed x(T) - xf) + nu'h`` (with ``phi``)."""
    S = _symbols(coll)
    z, g, q, path, sigma, lam, mu = (S[k] for k in ("z", "g", "q", "path", "sigma", "lam", "mu"))
    lgrad_nz, lr, _ = _nonzeros(ca.gradient(sigma * q + ca.dot(lam, g) + ca.dot(mu, path), z))
    xT, tf, zT, phi = (S[k] for k in ("xT", "tf", "zT", "phi"))
    tmult = ca.SX.sym("tmult", S["nfix"] + S["nh"])  # multipliers of the fixed final states and of h
    tlgrad_nz, tlr, _ = _nonzeros(ca.gradient(sigma * phi + ca.dot(tmult, ca.vertcat(S["fixed_T"], S["hT"])), zT))
    return {"residual": ca.Function("interval_kkt_residual", S["args"] + [sigma, lam, mu], [lgrad_nz, g, path, q]),
            "terminal": ca.Function("terminal_kkt_residual", [xT, tf, sigma, tmult], [tlgrad_nz, phi]),
            "lgrad": lr, "tlgrad": tlr}


class _Assembly:
    """Where each interval's and the terminal part's local entries go in the NLP (columns of
    their variables, rows of their constraints), its MX symbols and the mapped arguments."""

    def __init__(self, coll, graph):
        p, N, nw = coll.problem, coll.N, coll._nw
        free = p.free_time
        end = np.array(coll._end_rows(), int)
        nfix = int(coll._fixed.sum())
        ng, npi, nh = coll._ng, coll._npath * coll.scheme.degree, coll._nh
        self.N, self.npi, self.nfix = N, npi, nfix
        self.nV = nV = nw * N + (1 if free else 0)
        self.nG = ng * N + nfix + nh + npi * N
        path0 = ng * N + nfix + nh
        itf = nV - 1
        # local variable -> global column, per interval (-1: the parameter x0 of interval 0)
        k = np.arange(N)[:, None]
        cols_xs = np.where(k > 0, (k - 1) * nw + end[None, :], -1)
        self.cols = np.hstack([cols_xs, k * nw + np.arange(nw)[None, :]] + ([np.full((N, 1), itf)] if free else []))
        self.rows = np.where(np.arange(ng + npi)[None, :] < ng, k * ng + np.arange(ng + npi)[None, :],
                             path0 + k * npi + np.arange(ng + npi)[None, :] - ng)
        self.colT = np.concatenate([(N - 1) * nw + end] + ([np.array([itf])] if free else []))
        self.rowT = ng * N + np.arange(nfix + nh)
        # the NLP's symbols
        self.V, self.P = graph["x"], graph["p"]
        self.sigma, self.lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.nG)
        self.LAM = ca.reshape(self.lam_g[:ng * N], ng, N)
        self.terminal_lam = self.lam_g[ng * N:ng * N + nfix + nh]  # the fixed final states', then h's
        self.MU = ca.reshape(self.lam_g[path0:path0 + npi * N], npi, N) if npi else ca.MX(0, N)
        self.TF = graph["tf"] if free else p.tf
        s = coll._s
        self.at = [graph["XS"], graph["W"], self.TF, ca.DM(s[:-1]).T, ca.DM(np.diff(s)).T, graph["XD"]]
        self.XT = graph["XT"]

    def scatter(self, nrow, ncol, local_rc, terminal_rc, values, upper=False, dense=False):
        """One sparse matrix from the intervals' nonzeros (``(N, nloc)`` rows and columns),
        then the terminal part's, in the order of ``values``."""
        (r, c), (tr, tc) = local_rc, terminal_rc
        n_local = r.size
        S = _Scatter(nrow, ncol)
        S.add(r.ravel(), c.ravel(), np.arange(n_local))
        S.add(tr, tc, n_local + np.arange(tr.size))
        return S.matrix(values, n_local + tr.size, upper=upper, dense=dense)

    def vector(self, local_rows, terminal_rows, values):
        """A dense gradient (``nV`` x 1) from the intervals' entries at their local variables
        ``local_rows``, then the terminal part's at ``terminal_rows``."""
        return self.scatter(self.nV, 1, (self.cols[:, local_rows], np.zeros((self.N, local_rows.size), int)),
                            (self.colT[terminal_rows], np.zeros(terminal_rows.size, int)), values, dense=True)


def assembled_derivatives(coll, graph):
    """``{"grad_f", "jac_g", "hess_lag"}`` Functions of the NLP of ``coll``.

    Parameters
    ----------
    coll : Collocation
        Being built: its problem, scheme, mesh and layout.
    graph : dict
        The NLP's MX graph pieces (``x``, ``p``, ``f``, ``g``, ``W``, ``XS``, ``XD``,
        ``tf``, ``XT``) from :meth:`Collocation._build_nlp`.
    """
    A = _Assembly(coll, graph)
    local = coll.problem_part("derivatives", lambda: _local_parts(coll))
    (jr, jc), gr, (hr, hc) = local["jac"], local["grad"], local["hess"]
    (tjr, tjc), tgr, (thr, thc) = local["tjac"], local["tgrad"], local["thess"]
    J_all, G_all = local["first"].map(A.N)(*A.at)
    H_all = local["second"].map(A.N)(*A.at, A.sigma, A.LAM, A.MU)
    tJ, tG = local["terminal_first"](A.XT, A.TF)
    tH = local["terminal_second"](A.XT, A.TF, A.sigma, A.terminal_lam[A.nfix:])
    # global (row, col) of every interval's nonzeros: rows[k, local row], cols[k, local col]
    jac = A.scatter(A.nG, A.nV, (A.rows[:, jr], A.cols[:, jc]), (A.rowT[tjr], A.colT[tjc]),
                    ca.vertcat(ca.vec(J_all), tJ))
    grad = A.vector(gr, tgr, ca.vertcat(ca.vec(G_all), tG))
    hess = A.scatter(A.nV, A.nV, (A.cols[:, hr], A.cols[:, hc]), (A.colT[thr], A.colT[thc]),
                     ca.vertcat(ca.vec(H_all), tH), upper=True)
    V, P = A.V, A.P
    return {
        "grad_f": ca.Function("nlp_grad_f", [V, P], [graph["f"], grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [V, P], [graph["g"], jac], ["x", "p"], ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [V, P, A.sigma, A.lam_g], [hess],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }


def assembled_kkt_residual(coll, graph):
    """The Function ``(x, p, lam_f, lam_g) -> (grad_lag_x, g, f)`` of the NLP of ``coll``: the
    gradient of its Lagrangian ``lam_f f + lam_g' g``, the constraints and the objective, in
    one evaluation (Newton continuation, :mod:`ocp_chained.optimal.continuation`).

    Parameters
    ----------
    coll, graph
        As for :func:`assembled_derivatives` (``graph`` with ``g_terminal``).
    """
    A = _Assembly(coll, graph)
    local = coll.problem_part("kkt_residual", lambda: _local_residual_parts(coll))
    L_all, Gk, PATHk, Qk = local["residual"].map(A.N)(*A.at, A.sigma, A.LAM, A.MU)
    tL, tPhi = local["terminal"](A.XT, A.TF, A.sigma, A.terminal_lam)
    grad_lag = A.vector(local["lgrad"], local["tlgrad"], ca.vertcat(ca.vec(L_all), tL))
    g = ca.vertcat(ca.vec(Gk), graph["g_terminal"], ca.vec(PATHk) if A.npi else ca.MX(0, 1))
    return ca.Function("nlp_kkt_residual", [A.V, A.P, A.sigma, A.lam_g], [grad_lag, g, ca.sum2(Qk) + tPhi],
                       ["x", "p", "lam_f", "lam_g"], ["grad_lag_x", "g", "f"])
