"""Computed torque for the damped pendulum: the closed loop is ``theta'' = -kp theta - kd theta'``."""
import casadi as ca

from ocp_chained.laws import FeedbackLaw

KINDS = ("damped_pendulum", "pendulum_plugin.models:damped_pendulum")  # entry point, module path


def _applies(problem):
    return problem.model.kind in KINDS and not problem.is_tracking


def computed_torque(problem, kp=4.0, kd=4.0):
    """Computed-torque regulator of the damped pendulum to theta = 0.

    Parameters
    ----------
    problem : Problem
        A regulation problem of the ``damped_pendulum`` model.
    kp : float, default 4
        Stiffness of the closed loop [1/s^2], positive.
    kd : float, default 4
        Damping of the closed loop [1/s], positive (``kd^2 = 4 kp``: critically damped).
    """
    if not _applies(problem):
        raise ValueError(f"law computed_torque: needs a regulation problem of the damped_pendulum "
                         f"model; {problem.name!r} is not one")
    for name, value in (("kp", kp), ("kd", kd)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"law computed_torque: {name}: expected a positive number, got {value!r}")
    p = problem.model.params
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2)
    xhat, xd = ca.SX.sym("xhat", 0), ca.SX.sym("xd", problem.nxd)
    theta, omega = x[0], x[1]
    ml2 = p["m"] * p["l"] ** 2
    tau = p["m"] * p["g"] * p["l"] * ca.sin(theta) + p["c"] * omega + ml2 * (-kp * theta - kd * omega)
    fn = ca.Function("computed_torque", [t, x, xhat, xd], [tau], ["t", "x", "xhat", "xd"], ["u"])
    return FeedbackLaw(name="computed_torque", title="computed torque (PD on theta)", fn=fn,
                       params={"kp": float(kp), "kd": float(kd)})


computed_torque.summary = "computed-torque regulator of the damped pendulum (example plugin)"
computed_torque.applies = _applies
