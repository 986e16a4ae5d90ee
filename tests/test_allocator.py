"""The C heap of a solving process (ocp_chained/allocator.py): a repeated solve page-faults
its work space in again unless freed memory is kept."""
import json
import os
import subprocess
import sys

import pytest

from ocp_chained import allocator

SCRIPT = """
import json, resource
import ocp_chained as oc
from ocp_chained import allocator
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings
p = oc.load_problem("car_tracking")
c = Collocation(p, resolve_settings(p, "default", N=800))
first = c.solve()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
again = c.solve()
faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
print(json.dumps({"applied": allocator.keep_freed_memory(), "faults": faults,
                  "costs": [first.cost, again.cost]}))
"""


def _run(keep):
    env = dict(os.environ, **{allocator.ENVIRONMENT_VARIABLE: "1" if keep else "0"})
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not allocator.on_glibc(), reason="glibc only")
def test_kept_freed_memory_spares_a_repeated_solve_its_page_faults():
    kept, default = _run(True), _run(False)
    assert kept["applied"] and not default["applied"]
    # the default allocator maps and unmaps MUMPS's blocks: thousands of faults a solve
    assert default["faults"] > 2000, default
    assert kept["faults"] < 0.25 * default["faults"], (kept, default)  # measured: about 150-500 against 7600
    assert kept["costs"] == default["costs"]  # where the bytes come from changes no result


def test_the_environment_variable_turns_it_off(monkeypatch):
    monkeypatch.setitem(allocator._state, "done", False)
    monkeypatch.setitem(allocator._state, "applied", allocator._state["applied"])
    monkeypatch.setenv(allocator.ENVIRONMENT_VARIABLE, "off")
    assert allocator.keep_freed_memory() is False
    assert allocator._state["applied"] is False
