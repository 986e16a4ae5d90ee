"""Every fast path equals the plain computation it replaces: the compiled Riccati equation,
fundamental matrix and reference (CVODES + checked Hermite dense output) against SciPy's
integrators, buffered law calls against CasADi calls, forked workers against one process."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ocp_chained as oc
from ocp_chained.dense import HermiteDense, dense_output
from ocp_chained.laws import make_problem_law
from ocp_chained.ltv import LTVSystem, nominal_system
from ocp_chained.optimal import indirect_check, solve_optimal
from ocp_chained.parallel import forked
from ocp_chained.gramians import ucc_for_report
from ocp_chained.report.figures import build_figures, riccati_eigenvalues
from ocp_chained.riccati import solve_dre, solve_riccati


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


@pytest.fixture(scope="module")
def car():
    return oc.load_problem("car_tracking")


@pytest.fixture(scope="module")
def ppr():
    return oc.load_problem("ppr_tracking")


@pytest.mark.parametrize("name", ["car_tracking", "ppr_tracking"])
def test_compiled_riccati_equals_lsoda(name):
    p = oc.load_problem(name)
    compiled = solve_riccati(p)
    lsoda = solve_riccati(p, method="LSODA")
    inner = compiled.dre if hasattr(compiled, "dre") else compiled
    assert inner.method == "cvodes"
    t = np.linspace(p.t0, p.tf, 1001)
    assert rel(compiled.P(t), lsoda.P(t)) <= 1e-9
    assert rel(compiled.Pdot(t), lsoda.Pdot(t)) <= 1e-8


def test_compiled_dre_constant_data_is_the_are():
    A, B = np.array([[0.0, 1.0], [-2.0, -0.3]]), np.array([[0.0], [1.0]])
    sol = solve_dre(A, B, np.eye(2), [[0.5]], (0.0, 40.0))
    P = oc.riccati.solve_are(A, B, np.eye(2), [[0.5]])
    assert sol.method == "cvodes" and rel(sol.P(0.0), P) <= 1e-10


def test_python_data_fall_back_to_scipy():
    sol = solve_dre(lambda t: np.array([[0.0, 1.0], [-1.0 - 0.1 * math.sin(t), 0.0]]), [[0.0], [1.0]],
                    np.eye(2), [[1.0]], (0.0, 5.0))
    assert sol.method == "LSODA"
    with pytest.raises(ValueError, match="cvodes"):
        solve_dre(lambda t: np.eye(2), [[0.0], [1.0]], np.eye(2), [[1.0]], (0.0, 5.0), method="cvodes")


def test_hermite_dense_output_is_checked():
    # y' = cos t: y = sin t, the interpolant's error against the exact solution
    def run(m):
        t = np.linspace(0.0, 20.0, m)
        return t, np.sin(t)[:, None]

    dense = dense_output(run, lambda t, y: (np.cos(t)[:, None], -np.sin(t)[:, None]), 1e-12)
    s = np.linspace(0.0, 20.0, 7777)
    err = np.abs(dense(s)[0] - np.sin(s)).max()
    assert err <= 1e-12 and dense.error_estimate <= 1e-12
    assert isinstance(dense, HermiteDense) and dense.times.size >= 1025


def test_compiled_fundamental_matrix_equals_dop853(ppr):
    system = nominal_system(ppr, span=(0.0, 30.0), nominal="jacobian")
    python = LTVSystem(lambda t: system.A(t), system.B, system.C, (0.0, 30.0))
    t = np.linspace(0.0, 30.0, 41)
    assert rel(system.transition(t, 0.0), python.transition(t, 0.0)) <= 1e-9


def test_compiled_reference_equals_dop853(ppr):
    ref = ppr.reference
    t = np.linspace(ppr.t0, ppr.tf, 301)
    sol = solve_ivp(lambda s, x: np.asarray(ref.rhs(s, x)).ravel(), (ppr.t0, ppr.tf), ref.x0, method="DOP853",
                    rtol=1e-13, atol=1e-14, t_eval=t)
    assert rel(ppr.reference_state(t), sol.y.T) <= 1e-10


def test_buffered_law_call_equals_casadi(car):
    rng = np.random.default_rng(7)
    for name in ("sfso", "sfno", "ofso", "ofno"):
        law = make_problem_law(name, car)
        for _ in range(5):
            t, x = rng.uniform(0, 60), rng.normal(size=4)
            xh, xd = rng.normal(size=law.nxhat), rng.normal(size=car.nxd)
            assert np.array_equal(law(t, x, xh, xd), np.asarray(law.fn(t, x, xh, xd)).ravel())


def test_fast_function_dense_and_sparse_outputs():
    """Dense outputs (the Function's own buffer) and sparse ones (a densifying wrapper): both
    equal a plain CasADi call, densified."""
    import casadi as ca
    from ocp_chained.fastcall import FastFunction
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    dense = ca.Function("dense", [x, y], [ca.sin(x) * y[0], ca.mtimes(x, y.T)])
    sparse = ca.Function("sparse", [x, y], [ca.diag(x) * y[1], ca.jacobian(ca.sin(x), x)])
    rng = np.random.default_rng(3)
    for fn in (dense, sparse):
        fast = FastFunction(fn)
        for _ in range(3):
            a, b = rng.normal(size=3), rng.normal(size=2)
            got = fast(a, b)
            want = [np.asarray(ca.densify(v)) for v in fn(a, b)]
            assert len(got) == 2 and all(np.array_equal(g, w) for g, w in zip(got, want))
    with pytest.raises(ValueError, match="dense inputs only"):
        FastFunction(ca.Function("s_in", [ca.SX.sym("s", ca.Sparsity.diag(2))], [ca.SX(1)]))
    # nonzeros=True: each output's structural nonzeros, in its sparsity's (column-major) order
    nz = FastFunction(sparse, nonzeros=True)
    a, b = rng.normal(size=3), rng.normal(size=2)
    got = nz(a, b)
    want = [np.array(v.nonzeros()) for v in sparse(a, b)]
    assert [g.shape for g in got] == [(sparse.nnz_out(0),), (sparse.nnz_out(1),)] == [(3,), (3,)]
    assert all(np.array_equal(g, w) for g, w in zip(got, want))


def test_buffered_nlp_solve_equals_a_plain_nlpsol_call():
    """The collocation's Ipopt call through a buffer: the same primal-dual point and statistics
    as CasADi's own call of the same nlpsol (its stats come from the buffer's memory)."""
    from ocp_chained.optimal import Collocation
    from ocp_chained.presets import resolve_settings
    p = oc.load_problem("bryson_denham_bounded")  # state bounds: lam_x matters
    coll = Collocation(p, resolve_settings(p, N=40))
    seen = {}
    plain = coll._solver

    class Spy:  # the buffered solver, recording the arguments and results of its call
        def __init__(self, fast):
            self.fast, self.fn = fast, fast.fn

        def __call__(self, *args):
            seen["args"] = dict(zip(plain.name_in(), args))
            seen["out"] = dict(zip(plain.name_out(), self.fast(*args)))
            return tuple(seen["out"].values())

        def stats(self):
            return self.fast.stats()
    coll.solve()
    coll._cold = Spy(coll._cold)
    sol = coll.solve()
    ref = plain(**{k: np.ravel(v) * np.ones(plain.nnz_in(k)) for k, v in seen["args"].items()})
    for name in ("x", "f", "g", "lam_x", "lam_g"):
        assert np.array_equal(seen["out"][name].ravel(), np.asarray(ref[name]).ravel()), name
    assert sol.cost == float(ref["f"]) and sol.iterations == plain.stats()["iter_count"] > 5
    assert np.array_equal(sol.nlp["lam_g"], seen["out"]["lam_g"].ravel())


def test_forked_equals_serial_and_survives_a_dead_worker():
    import os
    calls = [lambda k=k: k * k for k in range(7)]
    assert forked(calls, workers=3) == forked(calls, workers=1) == [k * k for k in range(7)]
    parent = os.getpid()
    pids = forked([os.getpid] * 3, workers=3)
    assert pids[0] == parent and len(set(pids)) == 3  # the pieces really ran in the workers

    def fails():
        raise ValueError("in a worker")
    with pytest.raises(ValueError, match="in a worker"):  # raised here, not silently redone here
        forked([lambda: 1, fails], workers=2)

    def dies_in_a_worker():
        if os.getpid() != parent:
            os._exit(9)
        return "done here"
    assert forked([lambda: 1, dies_in_a_worker], workers=2) == [1, "done here"]


def test_report_figures_byte_identical_in_one_or_two_processes(car):
    comp = oc.compare(car, laws=["sfso", "ofno"], checks=False)
    eigen, ucc = riccati_eigenvalues(comp), ucc_for_report(car)
    one = [f.png for f in build_figures(comp, eigen, ucc, workers=1)]
    two = [f.png for f in build_figures(comp, eigen, ucc, workers=2)]
    assert one == two


def test_compare_with_a_worker_equals_one_process(car):
    a = oc.compare(car, laws=["sfso"], checks=True, workers=1)
    b = oc.compare(car, laws=["sfso"], checks=True, workers=2)
    assert a.optimal.cost == b.optimal.cost and a.optimal.status == b.optimal.status
    assert a.optimal.convergence == b.optimal.convergence
    assert a.laws["sfso"].metrics.cost == b.laws["sfso"].metrics.cost
    np.testing.assert_array_equal(a.optimal.x, b.optimal.x)


def test_indirect_check_time_budget(car):
    sol = solve_optimal(car)
    out = indirect_check(car, sol, budget_s=0.0)
    assert out["status"] == "skipped" and "time budget" in out["reason"]


def test_auto_falls_back_to_lsoda_where_cvodes_fails(ppr, monkeypatch):
    import ocp_chained.riccati as ric
    monkeypatch.setattr(ric, "REFERENCE_TOL", 0.0)  # every backward reference now "departs"
    with pytest.raises(RuntimeError, match="backward"):
        solve_riccati(ppr, method="cvodes")
    auto, lsoda = solve_riccati(ppr), solve_riccati(ppr, method="LSODA")
    t = np.linspace(ppr.t0, ppr.tf, 101)
    np.testing.assert_array_equal(auto.P(t), lsoda.P(t))  # the same SciPy integration
    assert getattr(auto, "dre", auto).method == "LSODA"  # and the solution says so


def test_terminal_weight_is_solved_once_per_problem(monkeypatch):
    import ocp_chained.riccati as ric
    p = oc.load_problem("car_tracking", {"cost.terminal": "riccati"})
    calls = []
    real = ric.solve_riccati
    monkeypatch.setattr(ric, "solve_riccati", lambda *a, **k: calls.append(1) or real(*a, **k))
    S1, S2 = ric.terminal_weight(p), ric.terminal_weight(p)
    assert len(calls) == 1 and S1 is S2
    ric.problem_riccati(p)
    assert len(calls) == 1  # the laws' Riccati solution is the same one
    integrations = []  # every Riccati integration, however it is reached
    real_solver = ric._solver
    monkeypatch.setattr(ric, "_solver", lambda *a, **k: integrations.append(1) or real_solver(*a, **k))
    make_problem_law("sfso", p), make_problem_law("sfno", p)  # laws built without one handed over
    assert integrations == []
    lsoda = real(p, method="LSODA").P(p.tf)  # an independent integration
    assert np.abs(S1 - lsoda).max() <= 1e-9 * np.abs(lsoda).max()


def test_mesh_independent_parts_are_built_once_per_problem():
    from ocp_chained.optimal import Collocation
    from ocp_chained.presets import resolve_settings
    p, fresh_problem = oc.load_problem("car_tracking"), oc.load_problem("car_tracking")
    a = Collocation(p, resolve_settings(p, "default", N=40))
    b = Collocation(p, resolve_settings(p, "default", N=80))
    fresh = Collocation(fresh_problem, resolve_settings(fresh_problem, "default", N=80))
    assert a._interval_function() is b._interval_function()
    assert fresh._interval_function() is not b._interval_function()
    sb, sf = b.solve(), fresh.solve()
    np.testing.assert_array_equal(sb.x, sf.x)
    assert sb.cost == sf.cost and sb.iterations == sf.iterations
    # a copy with another x0 reuses them (x0 is an NLP parameter) and solves as a fresh problem does
    moved = {"boundary.x0": [-1.5, -1.0, 3.0, 0.0]}
    copy, reloaded = p.with_initial(moved), p.with_overrides(moved)
    sc = Collocation(copy, resolve_settings(copy, "default", N=80))
    assert sc._interval_function() is b._interval_function()
    s1, s2 = sc.solve(), Collocation(reloaded, resolve_settings(reloaded, "default", N=80)).solve()
    np.testing.assert_array_equal(s1.x, s2.x)
    assert s1.cost == s2.cost != sb.cost


def test_power_form_equals_the_hermite_form():
    """HermiteDense's power coefficients against the Hermite form, inside and beyond the grid."""
    from ocp_chained.dense import COEFFICIENT_BYTES, _hermite5
    rng = np.random.default_rng(3)
    x = np.sort(rng.uniform(0.0, 5.0, 40))
    y, dy, ddy = rng.normal(size=(3, 40, 7))
    dense = HermiteDense(x, y, dy, ddy)
    t = np.concatenate([rng.uniform(-0.5, 5.5, 500), x])
    i = np.clip(np.searchsorted(x, t, side="right") - 1, 0, x.size - 2)
    h = (x[i + 1] - x[i])[:, None]
    s = (t - x[i])[:, None] / h
    hermite = _hermite5(s, h, y[i], dy[i], ddy[i], y[i + 1], dy[i + 1], ddy[i + 1]).T
    assert dense._coefficients is None and 6 * y.nbytes <= COEFFICIENT_BYTES
    np.testing.assert_allclose(dense(t), hermite, rtol=0, atol=1e-12 * np.abs(hermite).max())
    np.testing.assert_allclose(dense(x), y.T, rtol=0, atol=1e-13)  # it interpolates
    np.testing.assert_array_equal(dense.part(slice(2, 4))(t), dense(t)[2:4])


def test_riccati_and_ucc_load_neither_scipy_integrate_nor_matplotlib():
    """The report's Riccati solve and UCC worker (issue 16): SciPy's integrators only where
    CVODES fails, matplotlib only for figures."""
    import subprocess
    import sys
    code = ("import sys, ocp_chained as oc\n"
            "from ocp_chained.riccati import solve_riccati\n"
            "from ocp_chained.gramians import ucc_for_report\n"
            "p = oc.load_problem('car_tracking'); solve_riccati(p); ucc_for_report(p)\n"
            "print(sorted(m for m in ('scipy.integrate', 'matplotlib') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_interrupt_while_waiting_for_a_worker_stops_it():
    """Ctrl-C while ``forked`` waits: KeyboardInterrupt (not a closed-pipe OSError), no worker left."""
    import subprocess
    import sys
    code = ("import os, signal, subprocess, threading, time\n"
            "from ocp_chained.parallel import forked\n"
            "threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT)).start()\n"
            "try:\n"
            "    forked([lambda: 0, lambda: time.sleep(30)], workers=2)\n"
            "except KeyboardInterrupt:\n"
            "    print('interrupted')\n"
            "left = subprocess.run(['pgrep', '-P', str(os.getpid())], capture_output=True, text=True).stdout\n"
            "print('left:', left.split())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split("\n")[:2] == ["interrupted", "left: []"], out.stdout + out.stderr
