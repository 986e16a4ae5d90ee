"""Report pieces for the X4-flyer and the lateral X4-AUV ([Watanabe 2009]).

Chosen by what the problem's model declares (a kind of :data:`ocp_chained.models.aerial.VEHICLES`),
not by problem name; the manifold panels by what a law declares (an invariant-manifold law,
:func:`ocp_chained.laws.x4.uses_manifolds`). Everything is shown in the physical coordinates
``q = (x, y, z, phi, theta, psi)`` (z down), with the target ``q_d`` of the problem:

* position and attitude against time, law against optimum (the paper's position / attitude figures);
* the chained coordinates ``z(t) = Phi(q - q_d)`` (Figs. 2, 8);
* the inputs (the kinematic ``nu`` or the thrust and torques ``tau``), with the hover thrust;
* ``||s(t)||``, ``w(t)`` and ``|z1(t)|`` on a log scale: the manifolds, the invariant ``w`` and
  the distance to the singular surface ``z1 = 0``;
* the path in two views (top: x-y; side: x against the altitude ``-z``).

The section states, per law, the cost against ``J*``, the final error, the 2 % settling times,
the peak thrust (or speed), the distance to the singular surface and the switching time, and
why the law costs what it does.
"""
from __future__ import annotations

import html

import numpy as np

from ..analysis import trapezoid

from ..laws.x4 import chained_trajectory, uses_manifolds
from ..models.aerial import VEHICLES
from .figures import OPT_STYLE, Figure, _colors, _png, _subplots

__all__ = ["x4_figures", "x4_section"]

_Q = ("x", "y", "z", "φ", "θ", "ψ")
# the paper's figures of each example, by model kind
_SOURCES = {"x4_flyer": ("[Watanabe 2009] Figs. 4, 5", "[Watanabe 2009] Fig. 2", "[Watanabe 2009] Fig. 6"),
            "x4_auv": ("[Watanabe 2009] Figs. 10, 11", "[Watanabe 2009] Fig. 8", "[Watanabe 2009] Fig. 12"),
            "x4_flyer_dynamic": ("[Watanabe 2009] Figs. 14, 15", "", "[Watanabe 2009] Fig. 18"),
            "x4_auv_dynamic": ("[Watanabe 2009] Figs. 19, 20", "", "[Watanabe 2009] Fig. 23")}


def applies(comp):
    return comp.problem.model.kind in VEHICLES


def _target(comp):
    return comp.problem.state_target([comp.problem.tf])[0, :6]


def _finish(fig, axes, title):
    axes.flat[0].legend(fontsize=7, ncol=2)
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(title)
    fig.tight_layout()
    return _png(fig)


def pose_figure(comp, colors):
    opt, qd = comp.optimal, _target(comp)
    fig, axes = _subplots(3, 2, figsize=(10, 7.2), sharex=True)
    for i, ax in enumerate(axes.T.flat):
        ax.plot(opt.t, opt.x[:, i], **OPT_STYLE)
        for name, res in comp.laws.items():
            tr = res.trajectory
            ax.plot(tr.t, tr.x[:, i], color=colors[name], lw=1.1, label=name)
        ax.axhline(qd[i], color="k", ls=":", lw=0.8)
        ax.set_ylabel(_Q[i] + (" (m)" if i < 3 else " (rad)"))
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, axes, "Position and attitude, law against optimum (dotted: target)")


def chained_figure(comp, colors):
    vehicle, qd = VEHICLES[comp.problem.model.kind][0], _target(comp)
    fig, axes = _subplots(3, 2, figsize=(10, 7.2), sharex=True)
    z_opt = chained_trajectory(vehicle, comp.optimal.x[:, :6], qd)[0]
    for i, ax in enumerate(axes.T.flat):
        ax.plot(comp.optimal.t, z_opt[:, i], **OPT_STYLE)
        for name, res in comp.laws.items():
            tr = res.trajectory
            ax.plot(tr.t, chained_trajectory(vehicle, tr.x[:, :6], qd)[0][:, i], color=colors[name], lw=1.1,
                    label=name)
        ax.set_ylabel(f"z{i + 1}")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    return _finish(fig, axes, "Chained coordinates z = Φ(q − q_d)")


def inputs_figure(comp, colors):
    p, opt = comp.problem, comp.optimal
    fig, axes = _subplots(p.nu, 1, figsize=(9, 2.1 * p.nu + 0.8), sharex=True, squeeze=False)
    hover = p.model.params["m"] * p.model.params["g"] if p.model.kind == "x4_flyer_dynamic" else None
    for j, ax in enumerate(axes[:, 0]):
        ax.plot(opt.t, opt.u[:, j], **OPT_STYLE)
        for name, res in comp.laws.items():
            ax.plot(res.trajectory.t, res.trajectory.u[:, j], color=colors[name], lw=1.1, label=name)
        if j == 0 and hover is not None:
            ax.axhline(hover, color="k", ls=":", lw=0.8, label="m g")
        ax.set_ylabel(p.input_names[j])
    axes[-1, 0].set_xlabel("t (s)")
    return _finish(fig, axes, "Inputs, law against optimum")


def manifold_figure(comp, colors):
    vehicle, qd = VEHICLES[comp.problem.model.kind][0], _target(comp)
    fig, axes = _subplots(3, 1, figsize=(9, 7.0), sharex=True, squeeze=False)
    for name, res in comp.laws.items():
        tr = res.trajectory
        z, s, w = chained_trajectory(vehicle, tr.x[:, :6], qd)
        if uses_manifolds(res.law):
            axes[0, 0].semilogy(tr.t, np.maximum(np.linalg.norm(s, axis=1), 1e-300), color=colors[name], lw=1.1,
                                label=name)
            axes[1, 0].semilogy(tr.t, np.maximum(w, 1e-300), color=colors[name], lw=1.1, label=name)
        axes[2, 0].semilogy(tr.t, np.maximum(np.abs(z[:, 0]), 1e-300), color=colors[name], lw=1.1, label=name)
        for ts in tr.switch_times:
            axes[0, 0].axvline(ts, color=colors[name], ls=":", lw=1)
        if tr.stop_time is not None:
            axes[2, 0].axvline(tr.stop_time, color=colors[name], ls="--", lw=1)
    for ax, label in zip(axes[:, 0], ("‖s‖", "w = z1² + z2²", "|z1|")):
        ax.set_ylabel(label)
        if ax.get_lines():
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t (s)")
    return _finish(fig, axes, "Manifolds s, invariant w and distance |z1| to the singular surface (log)")


def path_figure(comp, colors):
    opt, qd, x0 = comp.optimal, _target(comp), comp.problem.x0
    fig, axes = _subplots(1, 2, figsize=(10, 4.4), squeeze=False)
    for ax, (i, j, sj, lab) in zip(axes[0], ((0, 1, 1, "y (m)"), (0, 2, -1, "altitude −z (m)"))):
        ax.plot(opt.x[:, i], sj * opt.x[:, j], **OPT_STYLE)
        for name, res in comp.laws.items():
            tr = res.trajectory
            ax.plot(tr.x[:, i], sj * tr.x[:, j], color=colors[name], lw=1.1, label=name)
        ax.plot(x0[i], sj * x0[j], "ko", ms=4)
        ax.plot(qd[i], sj * qd[j], "k*", ms=8)
        ax.set_xlabel("x (m)")
        ax.set_ylabel(lab)
        ax.set_aspect("equal", adjustable="datalim")
    axes[0, 0].set_title("top view")
    axes[0, 1].set_title("side view")
    return _finish(fig, axes, "Path of the vehicle (dot: start, star: target)")


def x4_figures(comp):
    """The family's figures (empty unless the problem's model is an X4 vehicle)."""
    if not applies(comp):
        return []
    kind = comp.problem.model.kind
    colors = _colors(list(comp.laws))
    src_pose, src_chained, src_inputs = _SOURCES[kind]
    dynamic = kind.endswith("_dynamic")
    figs = [
        Figure("x4_pose", "Position and attitude against time",
               "The physical coordinates under each law (thin) and along the optimum (thick grey); "
               "the dotted line is the target q_d.", src_pose, pose_figure(comp, colors)),
        Figure("x4_chained", "Chained coordinates",
               "z = Φ(q − q_d) of the chained form z1' = v1, z2' = v2, z3' = z2 v1, z4' = v3, "
               "z5' = z4 v1, z6' = v4 along each law and the optimum.", src_chained,
               chained_figure(comp, colors)),
        Figure("x4_inputs", "Thrust and torques" if dynamic else "Inputs",
               ("τ = (T, torques or arm forces) of each law and of the optimum; the dotted line is the "
                "hover thrust m g." if kind == "x4_flyer_dynamic" else
                "The vehicle's inputs under each law and along the optimum."), src_inputs,
               inputs_figure(comp, colors)),
        Figure("x4_manifolds", "Manifolds and singular surface",
               "‖s(t)‖ and w(t) for the invariant-manifold laws (dotted: the switching time), and "
               "|z1(t)| for every law: the laws divide by z1, and a run that reaches z1 = 0 stops "
               "there (dashed).", "", manifold_figure(comp, colors)),
        Figure("x4_path", "Path of the vehicle",
               "Top view (x, y) and side view (x, altitude −z; z points down) of the centre of mass "
               "under each law and along the optimum.", "", path_figure(comp, colors)),
    ]
    return figs


def _cost_parts(p, t, x, u):
    """``1/2 ∫ (x - x_ref)'Q(x - x_ref)`` and, per input, ``1/2 ∫ R_jj (u_j - u_ref_j)^2`` (trapezoid)."""
    e, du = x - p.state_target(t), u - p.input_target(t)
    state = float(trapezoid(0.5 * np.einsum("ki,ij,kj->k", e, p.Q, e), t))
    return state, [float(trapezoid(0.5 * p.R[j, j] * du[:, j] ** 2, t)) for j in range(p.nu)]


def _fmt(v, digits=4):
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{digits}g}"


def x4_section(comp):
    """HTML: the laws against the optimum in plain numbers (empty unless an X4 problem)."""
    if not applies(comp):
        return ""
    p, o = comp.problem, comp.optimal
    kind, qd = p.model.kind, _target(comp)
    vehicle = VEHICLES[kind][0]
    first = p.input_names[0]
    o_err = float(np.abs(o.x[-1, :6] - qd).max())
    o_peak = float(np.abs(o.u[:, 0]).max())
    o_x, o_u = _cost_parts(p, o.t, o.x, o.u)
    rows, parts = [], [f"The optimum costs J* = {_fmt(o.cost, 8)} ({html.escape(o.status)}); it ends "
                       f"{_fmt(o_err, 3)} from q_d (it only pays for the error, it need not reach it) "
                       f"with peak |{html.escape(first)}| = {_fmt(o_peak, 4)}."]
    for name, res in comp.laws.items():
        m, tr = res.metrics, res.trajectory
        z = chained_trajectory(vehicle, tr.x[:, :6], qd)[0]
        zmin = float(np.abs(z[:, 0]).min())
        err = float(np.abs(tr.x[-1, :6] - qd).max())
        peak = float(np.abs(tr.u[:, 0]).max())
        settle = ", ".join(_fmt(v, 3) for v in (m.settling or [None] * 6)[:6])
        sw = ", ".join(_fmt(t, 5) for t in tr.switch_times) or "—"
        state = tr.status if tr.stop_time is None else f"singular at t = {tr.stop_time:.6g} s"
        rows.append([f"<b>{html.escape(name)}</b>", _fmt(m.cost, 6),
                     "—" if m.gap is None or not np.isfinite(m.gap) else f"{m.cost / o.cost:.3g} ×",
                     _fmt(err, 3), settle, f"[{_fmt(m.input_min[0], 4)}, {_fmt(m.input_max[0], 4)}]",
                     _fmt(zmin, 3), sw, html.escape(state)])
        if tr.stop_time is not None:
            parts.append(f"<b>{html.escape(name)}</b> reaches the singular surface z1 = 0 of its "
                         f"chained coordinates at t = {tr.stop_time:.6g} s: the law divides by z1 and is "
                         "undefined there, so the run stops (no cost on the horizon). Starting from "
                         f"z1(0) = {_fmt(float(z[0, 0]), 4)}, nothing in the law keeps z1 from crossing.")
            continue
        xs, us = _cost_parts(p, tr.t, tr.x, tr.u)
        j = int(np.argmax(us))
        why = [f"<b>{html.escape(name)}</b> costs {_fmt(m.cost, 6)}, {m.cost / o.cost:.3g} × J*: "
               f"{_fmt(xs, 4)} from the state error (optimum {_fmt(o_x, 4)}) and {_fmt(sum(us), 4)} from "
               f"the inputs (optimum {_fmt(sum(o_u), 4)}), most of it from {html.escape(p.input_names[j])} "
               f"({_fmt(us[j], 4)} against {_fmt(o_u[j], 4)}). It ends "
               f"{_fmt(err, 3)} from q_d, with peak |{html.escape(first)}| = {_fmt(peak, 4)} against "
               f"{_fmt(o_peak, 4)} for the optimum"]
        if peak > 3 * o_peak:
            when = float(tr.t[np.argmax(np.abs(tr.u[:, 0]))])
            why.append(f"; the peak comes at t = {_fmt(when, 3)} s" +
                       (", where ν(0) = 0 meets the kinematic law's ν_des(q0) and the backstepping "
                        "removes the mismatch at the rate C" if kind.endswith("_dynamic") and when < 0.05 else ""))
        if tr.switch_times:
            why.append(f"; it switches at T = {_fmt(tr.switch_times[0], 5)} s, after which s is frozen at "
                       "s(T) and z3, z5 settle at s(T) instead of 0")
        why.append(f"; it stays at |z1| ≥ {_fmt(zmin, 3)} from the singular surface.")
        parts.append("".join(why))
    header = ["law", "cost J", "J / J*", "max |q − q_d| at tf", "2 % settling x, y, z, φ, θ, ψ (s)",
              f"{html.escape(first)} range", "min |z1|", "switch (s)", "status"]
    table = ("<table><thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead><tbody>"
             + "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
             + "</tbody></table>")
    return ('<section id="x4" class="summary"><h2>The vehicle: laws against the optimum</h2><p>'
            + "</p><p>".join(parts) + "</p>" + table + "</section>")
