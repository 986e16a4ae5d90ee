"""Example ocp_chained plugin: the damped pendulum and a computed-torque law for it.

ocp_chained finds both through the entry points of ``pyproject.toml``; this package never
imports a private part of ocp_chained, only ``ocp_chained.models.build_model`` and
``ocp_chained.laws.FeedbackLaw``.
"""
