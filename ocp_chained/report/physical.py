"""Map error-coordinate trajectories back to the physical plant of a problem.

Model state from the error by the model's inverse error map (``x = x_d * x_e`` for the
group error, [NearOpt] eq. 3; ``x = x_e + x_d`` otherwise); physical state through the
inverse transform; physical inputs through the inverse input map (e.g. the PPR feedback
map (30) gives the torques).
"""
from __future__ import annotations

import casadi as ca
import numpy as np



def physical_path(problem, t, x, xd, u=None):
    """Physical states ``(K, nxp)`` of the error trajectory ``x`` (or inputs when ``u`` is given).

    Parameters
    ----------
    problem : Problem
        With a ``[physical]`` plant.
    t : ndarray (K,)
    x : ndarray (K, nx)
        Problem (error) states.
    xd : ndarray (K, nx)
        Reference states at ``t`` (ignored for regulation problems).
    u : ndarray (K, nu), optional
        Problem inputs (feedback parts ``v``); then the physical inputs are returned.
    """
    p = problem
    tr = p.physical.transform
    xs = ca.SX.sym("x", p.nx)
    xds = ca.SX.sym("xd", p.nx)
    xc = p.model.error_inverse(p.error)(xs, xds) if p.is_tracking else xs
    ts = ca.SX.sym("t")
    q = tr.state_inv(xc)
    if u is None:
        out = q
        us = ca.SX.sym("u", 0)
    else:
        us = ca.SX.sym("u", p.nu)
        ud = p.reference.ud_sx(ts) if p.is_tracking else 0
        out = tr.input_inv(q, ud + us)
    fn = ca.Function("phys", [ts, xs, xds, us], [out]).map(len(t))
    xd = np.zeros((len(t), p.nx)) if not p.is_tracking else np.asarray(xd)
    uu = np.zeros((len(t), 0)) if u is None else np.asarray(u)
    return np.array(fn(np.asarray(t).reshape(1, -1), np.asarray(x).T, xd.T, uu.T)).T
