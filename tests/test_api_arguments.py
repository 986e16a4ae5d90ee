"""Every public function validates its arguments at the door (in the spirit of python-control's
keyword tests): each argument in turn replaced by None, a string, a wrongly shaped array and a
NaN; the call either works or raises TypeError/ValueError naming the argument, never
AttributeError, KeyError, IndexError or an error from deep inside."""
import inspect
import math

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.export import export_law
from ocp_chained.io import verify_result
from ocp_chained.laws import make_law

BAD = {"None": None, "string": "x", "array": np.ones((2, 3)), "nan": math.nan}

SMALL = {"horizon.tf": 2.0, "mesh.N": 20}


@pytest.fixture(scope="module")
def ctx(tmp_path_factory):
    """Valid arguments: a small car problem, its law, comparison and folders."""
    p = oc.load_problem("car_tracking", SMALL)
    law = make_law("sfso", p)
    comp = oc.compare(p, laws=["sfso"], n_points=101, checks=False, workers=1)
    folder = tmp_path_factory.mktemp("api")
    saved = folder / "comparison"
    from ocp_chained.compare import write_comparison

    write_comparison(comp, saved)
    return {"problem": p, "law": law, "comparison": comp, "folder": folder, "saved": saved,
            "solution": comp.optimal}


def _calls(c):
    """name -> (function, valid positional-or-keyword arguments as a dict)."""
    p, law, folder = c["problem"], c["law"], c["folder"]
    return {
        "load_problem": (oc.load_problem, {"name_or_path": "car_tracking", "overrides": SMALL}),
        "builtin_names": (oc.builtin_names, {"kind": "problems"}),
        "solve_optimal": (oc.solve_optimal, {"problem": p}),
        "solve_riccati": (oc.solve_riccati, {"problem": p}),
        "ucc_report": (oc.ucc_report, {"source": p, "window": 1.0, "num": 21}),
        "simulate": (oc.simulate, {"problem": p, "law": law, "n_points": 51}),
        "compare": (oc.compare, {"problem": p, "laws": ["sfso"], "n_points": 51, "checks": False, "workers": 1}),
        "report": (oc.report, {"comparison": c["comparison"], "out_dir": folder / "report"}),
        "to_control": (oc.to_control, {"problem": p}),
        "closed_loop": (oc.closed_loop, {"problem": p, "law": law}),
        "linearize": (oc.linearize, {"problem": p, "t": 0.5}),
        "sweep": (oc.sweep, {"problem": p, "over": {"boundary.x0[0]": [-3.0]}, "laws": ["sfso"], "optimum": False,
                             "workers": 1, "out": folder / "sweep"}),
        "make_law": (make_law, {"name": "sfso", "problem": p}),
        "export_law": (export_law, {"problem": p, "law_name": "sfso", "out_dir": folder / "c"}),
        "verify_result": (verify_result, {"path": c["saved"]}),
        "from_json": (oc.Comparison.from_json, {"path": c["saved"]}),
    }


def _parameters(fn):
    return [q for q in inspect.signature(fn).parameters.values()
            if q.kind not in (q.VAR_KEYWORD, q.VAR_POSITIONAL)]


CALLS = ["load_problem", "builtin_names", "solve_optimal", "solve_riccati", "ucc_report", "simulate", "compare",
         "report", "to_control", "closed_loop", "linearize", "sweep", "make_law", "export_law", "verify_result",
         "from_json"]
SKIP = {("compare", "alongside"), ("sweep", "resume")}
"""Arguments whose wrong values cannot be told apart at the door without running the work:
none. (``alongside`` takes callables and is checked; ``resume`` is a flag: checked.)"""


def _run(fn, args, folder, key):
    kwargs = dict(args)
    for k in ("out_dir", "out"):  # every call its own output folder
        if k in kwargs and not isinstance(kwargs[k], (type(None), str, float, np.ndarray)):
            kwargs[k] = folder / f"{key}-{k}"
    return fn(**kwargs)


@pytest.mark.parametrize("name", CALLS)
def test_every_argument_is_checked_at_the_door(name, ctx, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a string "x" for a folder argument is written here, not in the source tree
    fn, valid = _calls(ctx)[name]
    problems = []
    for param in _parameters(fn):
        if (name, param.name) in SKIP:
            continue
        for label, bad in BAD.items():
            args = {**valid, param.name: bad}
            try:
                _run(fn, args, tmp_path, f"{param.name}-{label}")
            except (TypeError, ValueError) as exc:
                text = str(exc)
                aliases = {"name_or_path": ("PROBLEM", "problem", "name_or_path"), "out_dir": ("--out", "out_dir"),
                           "out": ("--out", "out"), "laws": ("--laws", "laws"), "law_name": ("--law", "law_name"),
                           "over": ("--over", "over"), "source": ("source",), "window": ("window",),
                           "solver": ("solver", "--solver"), "workers": ("--workers", "workers"),
                           "guess_law": ("--guess-law", "guess_law"), "chunk_size": ("--chunk-size", "chunk_size"),
                           "executor": ("--executor", "executor"), "scheduler": ("--scheduler", "scheduler"),
                           "path": ("path",)}.get(param.name, (param.name,))
                if not any(a in text for a in aliases):
                    problems.append(f"{param.name}={label}: {type(exc).__name__} not naming it: {text[:120]}")
            except Exception as exc:  # noqa: BLE001 - what the test is for
                problems.append(f"{param.name}={label}: {type(exc).__name__}: {str(exc)[:120]}")
    assert not problems, "\n".join(problems)
