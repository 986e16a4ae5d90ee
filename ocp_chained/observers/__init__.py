"""Observers: the LTV observer of [NearOpt] (eqs. 58-60)."""
from .ltv import ltv_observer, observer_gramian

__all__ = ["ltv_observer", "observer_gramian"]
