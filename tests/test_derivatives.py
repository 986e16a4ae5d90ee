"""The assembled NLP derivatives (optimal/derivatives.py) against CasADi's own, problem class by
problem class: same sparsity, values equal to round-off, same solution."""
import casadi as ca
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.optimal import Collocation
from ocp_chained.presets import resolve_settings

CASES = {
    "car (tracking, group error)": ("car_tracking", {}, {"N": 40}),
    "PPR (reference state in the dynamics)": ("ppr_tracking", {}, {"N": 30}),
    "free final time (brachistochrone)": ("brachistochrone", {}, {"N": 30}),
    "min time, bounded input, Legendre": ("min_time_double_integrator", {}, {"N": 20, "scheme": "legendre"}),
    "state bound, Legendre degree 5": ("bryson_denham_bounded", {}, {"N": 20, "scheme": "legendre", "degree": 5}),
    "partly free final state": ("double_integrator_partial", {}, {"N": 20}),
    "terminal weight": ("double_integrator_lqr", {}, {"N": 20}),
    "path, terminal constraint, Lagrange and Mayer terms, free time": (
        "bryson_denham", {"horizon.tf": "free", "horizon.tf_bounds": [0.5, 2.0],
                          "boundary.xf": ["free", "free"], "boundary.terminal": ["x", "v + 1"],
                          "constraints.path": ["x - 0.2", "u*u - 9"], "cost.lagrange": "0.1*x^2*v^2",
                          "cost.mayer": "v^4 + x*v", "cost.time": 0.3}, {"N": 20}),
}


def _points(coll, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=coll._nlp["x"].numel())
    if coll.problem.free_time:
        x[-1] = coll.problem.tf
    return x, rng.normal(size=coll._nlp["p"].numel()), 0.7, rng.normal(size=coll._nlp["g"].numel())


@pytest.mark.parametrize("case", list(CASES))
def test_assembled_equal_casadi(case):
    name, overrides, options = CASES[case]
    p = oc.load_problem(name, overrides)
    settings = resolve_settings(p, "default", **options)
    mine, ref = Collocation(p, settings), Collocation(p, settings, derivatives="casadi")
    assert mine.derivatives == "assembled" and ref.derivatives == "casadi"
    for seed in range(3):
        x, par, sigma, lam = _points(mine, seed)
        for fn, args in (("nlp_grad_f", (x, par)), ("nlp_jac_g", (x, par)), ("nlp_hess_l", (x, par, sigma, lam))):
            a = [ca.DM(v) for v in mine._solver.get_function(fn)(*args)] if fn != "nlp_hess_l" else \
                [ca.DM(mine._solver.get_function(fn)(*args))]
            b = [ca.DM(v) for v in ref._solver.get_function(fn)(*args)] if fn != "nlp_hess_l" else \
                [ca.DM(ref._solver.get_function(fn)(*args))]
            for i, (u, v) in enumerate(zip(a, b)):
                assert u.sparsity() == v.sparsity(), f"{fn}[{i}]: another sparsity"
                scale = max(float(ca.norm_inf(v)), 1e-300)
                assert float(ca.norm_inf(u - v)) <= 1e-14 * scale, f"{fn}[{i}]"


@pytest.mark.parametrize("case", list(CASES))
def test_kkt_residual_equals_casadi(case):
    """The assembled KKT residual (Newton continuation's): the gradient of sigma f + lam'g by
    CasADi's reverse mode of the whole NLP graph, g and f, equal to round-off."""
    name, overrides, options = CASES[case]
    p = oc.load_problem(name, overrides)
    coll = Collocation(p, resolve_settings(p, "default", **options))
    nlp = coll._nlp
    lam_sym, sigma_sym = ca.MX.sym("lam", nlp["g"].numel()), ca.MX.sym("sigma")
    ref = ca.Function("ref", [nlp["x"], nlp["p"], sigma_sym, lam_sym],
                      [ca.gradient(sigma_sym * nlp["f"] + ca.dot(lam_sym, nlp["g"]), nlp["x"]), nlp["g"], nlp["f"]])
    mine = coll.kkt_residual()
    for seed in range(3):
        args = _points(coll, seed)
        for u, v in zip(mine(*args), ref(*args)):
            u, v = np.asarray(ca.densify(u)), np.asarray(ca.densify(v))
            assert u.shape == v.shape and np.abs(u - v).max() <= 1e-14 * max(np.abs(v).max(), 1e-300)


@pytest.mark.parametrize("case", ["car (tracking, group error)", "path, terminal constraint, Lagrange and Mayer terms, free time"])
def test_same_solution(case):
    name, overrides, options = CASES[case]
    p = oc.load_problem(name, overrides)
    settings = resolve_settings(p, "default", **options)
    a = Collocation(p, settings).solve()
    b = Collocation(p, settings, derivatives="casadi").solve()
    assert a.status == b.status and a.iterations == b.iterations
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-10 * max(1.0, np.abs(b.x).max()))


def test_bad_option():
    p = oc.load_problem("bryson_denham")
    with pytest.raises(ValueError, match="derivatives"):
        Collocation(p, derivatives="finite differences")
