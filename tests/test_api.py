"""Public API hygiene: every argument of a public callable is documented, unknown keywords are rejected."""
import inspect
import re

import pytest

import ocp_chained as oc
from ocp_chained import laws
from ocp_chained.simulate import Simulator, simulate
from ocp_chained.analysis import residue
from ocp_chained.laws import near_optimal
from ocp_chained.laws.backstepping import backstepping
from ocp_chained.models import get_model
from ocp_chained.models import chained, custom, second_order, vehicles
from ocp_chained.observers import ltv_observer

PUBLIC = [oc.load_problem, oc.solve_optimal, oc.solve_riccati, oc.ucc_report, oc.compare, oc.report,
          simulate, Simulator, Simulator.run, laws.make_law, residue, ltv_observer,
          near_optimal.sfso, near_optimal.sfno, near_optimal.ofso, near_optimal.ofno, backstepping,
          chained.chained, custom.custom, vehicles.car_like, vehicles.unicycle, second_order.ppr,
          oc.Problem]


def _documented(obj):
    doc = inspect.getdoc(obj.__init__ if inspect.isclass(obj) and obj.__init__.__doc__ else obj) or ""
    doc += "\n" + (inspect.getdoc(obj) or "")
    names = set()
    for line in doc.splitlines():
        m = re.match(r"^\s*([A-Za-z_][\w, ]*?)\s*:\s", line)
        if m:
            names.update(n.strip() for n in m.group(1).split(","))
    return names


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: getattr(o, "__qualname__", str(o)))
def test_every_argument_is_documented(obj):
    sig = inspect.signature(obj)
    params = [p.name for p in sig.parameters.values()
              if p.name not in ("self", "problem") and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
    missing = [p for p in params if p not in _documented(obj)]
    assert not missing, f"{obj.__qualname__}: undocumented {missing}"


def test_unknown_keywords_are_rejected():
    car = oc.load_problem("car_tracking")
    with pytest.raises(TypeError, match="frobnicate"):
        oc.solve_optimal(car, frobnicate=1)
    with pytest.raises(TypeError, match="frobnicate"):
        oc.solve_riccati(car, frobnicate=1)
    with pytest.raises(TypeError, match="frobnicate"):
        simulate(car, laws.make_law("sfso", car), frobnicate=1)
    with pytest.raises(ValueError, match="frobnicate"):
        laws.make_law("sfso", car, frobnicate=1)
    with pytest.raises(TypeError, match="frobnicate"):
        get_model("chained", frobnicate=1)
    with pytest.raises(TypeError):
        oc.compare(car, ["sfso"], frobnicate=1)
