"""The damped pendulum ``m l^2 theta'' = -m g l sin(theta) - c theta' + tau``."""
import math

import casadi as ca

from ocp_chained.models import build_model


def _positive(name, value, allow_zero=False):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"model.params.{name}: expected a {'non-negative' if allow_zero else 'positive'} "
                         f"finite number, got {value!r}")
    return float(value)


def damped_pendulum(m=1.0, l=1.0, g=9.81, c=0.1):
    """A point mass ``m`` [kg] on a massless rod of length ``l`` [m], gravity ``g`` [m/s^2],
    viscous joint friction ``c`` [N m s], joint torque ``tau`` [N m].

    Returns
    -------
    Model
        ``kind="damped_pendulum"``, states ``(theta, omega)`` (angle from the downward
        vertical [rad] and its rate [rad/s]), input ``(tau,)``.
    """
    m, l, g = _positive("m", m), _positive("l", l), _positive("g", g)
    c = _positive("c", c, allow_zero=True)
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    theta, omega = x[0], x[1]
    xdot = ca.vertcat(omega, (-m * g * l * ca.sin(theta) - c * omega + u[0]) / (m * l**2))
    return build_model("damped_pendulum", ("theta", "omega"), ("tau",), {"m": m, "l": l, "g": g, "c": c},
                       t, x, u, xdot)
