"""The C export of a law: compiled with -Wall -Werror, called from a C harness at 1000 random
points, it matches the Python law to 1e-12 (sfno on car_tracking, backstepping on ppr_tracking)."""
import shutil
import subprocess

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.cli import main
from ocp_chained.export import export_law
from ocp_chained.laws import make_law

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (.ci/run installs one)")
POINTS = 1000

HARNESS = r"""
#include <stdio.h>
#include "{base}.h"
/* reads POINTS lines "t x[NX] xhat[NXHAT] xd[NXD]" from stdin, prints u[NU] per line */
int main(void) {{
  double t, x[{nx}], xhat[{nxhat} + 1], xd[{nxd} + 1], u[{nu}];
  int i, k;
  for (k = 0; k < {points}; ++k) {{
    if (scanf("%lf", &t) != 1) return 2;
    for (i = 0; i < {nx}; ++i) if (scanf("%lf", &x[i]) != 1) return 2;
    for (i = 0; i < {nxhat}; ++i) if (scanf("%lf", &xhat[i]) != 1) return 2;
    for (i = 0; i < {nxd}; ++i) if (scanf("%lf", &xd[i]) != 1) return 2;
    if ({base}_law_eval(t, x, xhat, xd, u)) return 3;
    for (i = 0; i < {nu}; ++i) printf("%.17g%c", u[i], i + 1 < {nu} ? ' ' : '\n');
  }}
  return 0;
}}
"""


def _compile(tmp_path, exp, problem, law):
    dims = dict(nx=problem.nx, nxhat=law.nxhat, nxd=problem.nxd, nu=problem.nu)
    main_c = tmp_path / "harness.c"
    main_c.write_text(HARNESS.format(base=exp.source.stem, points=POINTS, **dims))
    exe = tmp_path / "harness"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Werror", "-I", str(exp.folder), str(exp.source),
                    str(main_c), "-o", str(exe), "-lm"], check=True, capture_output=True, text=True)
    return exe


@needs_cc
@pytest.mark.parametrize("name,law_name,scale", [("car_tracking", "sfno", 1.0),
                                                 ("ppr_tracking", "backstepping", 0.5)])
def test_exported_law_matches_python(tmp_path, name, law_name, scale):
    problem = oc.load_problem(name)
    exp = export_law(problem, law_name, tmp_path / "c")
    assert {p.name for p in exp.folder.iterdir()} >= {f"{law_name}.c", f"{law_name}.h", "README.md"}
    assert f"int {law_name}_law_eval(double t, const double *x, const double *xhat, const double *xd, " \
           "double *u);" in exp.header.read_text()
    law = make_law(law_name, problem)
    exe = _compile(tmp_path, exp, problem, law)
    rng = np.random.default_rng(17)
    t = rng.uniform(problem.t0, problem.tf, POINTS)
    x = scale * rng.standard_normal((POINTS, problem.nx))
    xhat = rng.standard_normal((POINTS, law.nxhat))
    xd = scale * rng.standard_normal((POINTS, problem.nxd))
    rows = np.column_stack([t, x, xhat, xd])
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    u_c = np.loadtxt(run.stdout.splitlines()).reshape(POINTS, problem.nu)
    u_py = np.array(law.fn.map(POINTS)(t, x.T, xhat.T, xd.T)).T
    err = np.abs(u_c - u_py) / np.maximum(1.0, np.abs(u_py))
    print(f"{law_name}: max relative difference C vs Python {err.max():.3g}")
    assert np.all(np.isfinite(u_py)) and err.max() <= 1e-12, err.max()
    assert np.abs(u_py).max() > 0.1  # the points exercise the law, not its zero


@needs_cc
def test_exported_reference_input_and_observer(tmp_path):
    """An output-feedback law exports its observer and u_d(t); the C code compiles warning-free."""
    problem = oc.load_problem("car_tracking")
    exp = export_law(problem, "ofno", tmp_path / "c", delta=1.5)
    roles = [f.role for f in exp.functions]
    assert roles == ["law", "ud", "observer", "estimate"]
    assert exp.params["delta"] == 1.5
    header = exp.header.read_text()
    assert "extern const double ofno_xhat0[3];" in header
    assert "int ofno_observer_eval(double t, const double *xhat, const double *x, const double *u, " \
           "double *xhat_dot);" in header
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", "-c", str(exp.source), "-o", str(tmp_path / "o.o")],
                   check=True, capture_output=True)
    ud = next(f for f in exp.functions if f.role == "ud").fn  # the problem's reference input
    ts = np.linspace(problem.t0, problem.tf, 7)
    assert np.abs(np.array(ud.map(7)(ts)).T - problem.reference.ud_values(ts)).max() <= 1e-14


@needs_cc
@pytest.mark.parametrize("name,law_name,roles", [
    ("unicycle_switching", "scaling_switching", ["law", "mode:phase1", "mode:phase2", "mode:rest"]),
    ("x4_flyer_sigma", "sigma_direct", ["law", "singular"])])
def test_hybrid_and_singular_laws_export(tmp_path, name, law_name, roles):
    """A hybrid law exports every mode (the schedule stays with the caller, as README.md says), a
    law with a singular surface exports g(t, x); both compile with -Wall -Werror."""
    problem = oc.load_problem(name)
    exp = export_law(problem, law_name, tmp_path / "c")
    assert [f.role for f in exp.functions] == roles
    assert ("schedule" in exp.readme.read_text()) == (len(roles) > 2)
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", "-c", str(exp.source), "-o", str(tmp_path / "o.o")],
                   check=True, capture_output=True)
    law = make_law(law_name, problem)
    for f in exp.functions:  # the exported Functions are the law's own, renamed with dense outputs
        kind, _, mode = f.role.partition(":")
        own = {"law": law.fn, "singular": law.singular}.get(kind) or law.modes[mode]
        args = [np.linspace(0.1, 0.9, k) if k != 1 else 0.3 for _, k in f.inputs]
        assert np.array_equal(np.array(f.fn(*args)), np.array(own(*args)))


def test_export_cli(tmp_path, capsys):
    out = tmp_path / "law"
    assert main(["export", "ppr_tracking", "--law", "backstepping", "--out", str(out),
                 "--law-set", "backstepping.k1=3"]) == 0
    assert (out / "backstepping.c").is_file() and (out / "README.md").is_file()
    assert "| `k1` | `3.0` |" in (out / "README.md").read_text()
    assert "backstepping.c" in capsys.readouterr().out
    assert main(["export", "ppr_tracking", "--law", "sfno", "--out", str(tmp_path / "x")]) == 2
    assert "law sfno" in capsys.readouterr().err
    assert main(["export", "ppr_tracking", "--law", "backstepping", "--out", str(tmp_path / "y"),
                 "--law-set", "backstepping.kk=3"]) == 2
    assert "laws.backstepping.kk" in capsys.readouterr().err
