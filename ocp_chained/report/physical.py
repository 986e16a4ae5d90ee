"""Map error-coordinate trajectories back to the physical plant of a problem.

Chained state: ``x = x_d * x_e`` for the group error (seed 001 §1.4) or ``x = x_e + x_d``;
physical state through the inverse transform; physical inputs through the inverse input map
(e.g. the PPR feedback map (30) gives the torques).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..models.chained import chains_of, group_product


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
    if not p.is_tracking:
        xc = xs
    elif p.error == "group":
        xc = group_product(xds, xs, chains_of(p.model))
    else:
        xc = xs + xds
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
