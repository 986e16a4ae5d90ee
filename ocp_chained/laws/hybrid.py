"""Hybrid feedback laws: a law with internal modes and a switching schedule.

A :class:`HybridLaw` is a :class:`~ocp_chained.laws.base.FeedbackLaw` whose input depends on
an internal mode as well as on the state: one CasADi Function per mode, and a ``schedule``
that, from the initial time and state, gives the modes in order with the times at which
they start. The simulator integrates each mode on its own interval and stops the integrator
exactly at every switching time (the switch is an event of the integration, not a jump
discovered by stepping past it), and reports the switching times in the trajectory.

``fn`` (the :class:`FeedbackLaw` attribute) is the mode that is active once all switching is
over; metrics that take a law as a single Function (the optimality residue) use it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .base import FeedbackLaw

__all__ = ["HybridLaw"]


@dataclass(frozen=True)
class HybridLaw(FeedbackLaw):
    """A feedback law with modes.

    Attributes
    ----------
    modes : dict
        Mode name -> casadi.Function ``(t, x, xhat, xd) -> u``.
    schedule : callable
        ``schedule(t0, x0) -> [(mode, t_start), ...]``: the modes in order from the initial
        time ``t0`` and state ``x0`` (numpy), the first starting at ``t0``; later start times
        are the switching times.
    lyapunov : dict
        Mode name -> casadi.Function ``(t, x) -> V``: the mode's Lyapunov function, where the
        law has one (for the report's ``V(t)`` figure).
    guards : dict
        Mode name -> casadi.Function ``(t, x) -> g`` (scalar): the mode ends at the first
        time ``g <= 0``, located by the simulator as an event of the integration; the
        schedule then gives the next mode the start time ``None`` (not known in advance).
    """

    modes: dict = field(default_factory=dict)
    schedule: object = None
    lyapunov: dict = field(default_factory=dict)
    guards: dict = field(default_factory=dict)

    def segments(self, t0, x0):
        """The schedule from ``(t0, x0)``, checked: ``[(mode, t_start), ...]``."""
        plan = list(self.schedule(float(t0), x0))
        if not plan or plan[0][1] != t0:
            raise ValueError(f"law {self.name}: the schedule must start at t0 = {t0:g}, got {plan!r}")
        known = [(m, a) for m, a in plan if a is not None]  # None: located (a guard of the mode before)
        for (m, a), (_, b) in zip(known, known[1:]):
            if not b > a:
                raise ValueError(f"law {self.name}: switching times must increase, got {plan!r}")
        for (m, a), (_, b) in zip(plan, plan[1:]):
            if b is None and m not in self.guards:
                raise ValueError(f"law {self.name}: mode {m!r} has no guard to end it, got {plan!r}")
        for m, _ in plan:
            if m not in self.modes:
                raise ValueError(f"law {self.name}: unknown mode {m!r} in the schedule")
        return plan
