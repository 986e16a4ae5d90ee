"""Newton continuation (optimal/continuation.py) against Ipopt's cold solves of the same NLP,
its inertia against the eigenvalues of the regularised KKT matrix, and the cases it refuses."""
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.optimal import Collocation
from ocp_chained.optimal import continuation as cont
from ocp_chained.optimal.continuation import NewtonContinuation, continuation_unavailable
from ocp_chained.presets import resolve_settings


@pytest.fixture(scope="module")
def car():
    p = oc.load_problem("car_tracking")
    return Collocation(p, resolve_settings(p))


def _x0(coll, **components):
    x0 = coll.problem.x0.copy()
    for i, v in components.items():
        x0[int(i[1:])] = v
    return x0


def test_newton_from_a_neighbour_equals_ipopt_cold(car):
    """Along a row of initial states, each optimum by Newton from the previous one: the same
    point as Ipopt started cold (J* to 1e-12, states, controls, costates), a certified status."""
    newton = NewtonContinuation(car)
    previous = car.solve(x0=_x0(car, i2=2.9))
    for x3 in (3.0, 3.1, 3.3):
        x0 = _x0(car, i2=x3)
        got, want = newton.solve(x0, previous), car.solve(x0=x0)
        assert got is not None and want.status == "optimal"
        assert (got.status, got.method, got.ipopt_status, got.converged) == ("optimal", "newton", "not run", True)
        assert 1 <= got.iterations <= cont.MAX_STEPS
        assert got.cost == pytest.approx(want.cost, rel=1e-12, abs=0)
        for field in ("x", "u", "lam"):
            a, b = getattr(got, field), getattr(want, field)
            assert np.abs(a - b).max() <= 1e-8 * max(1.0, np.abs(b).max()), field
        assert got.pmp["stationarity_max"] <= 1e-8 and got.mesh_error["estimate"] == pytest.approx(
            want.mesh_error["estimate"], rel=1e-6)
        np.testing.assert_array_equal(got.nlp["lam_x"], 0.0)
        previous = got


def test_inertia_is_that_of_the_regularised_kkt_matrix():
    """D's signs from QDLDL count the eigenvalues of [H + d I, J'; J, -d I]: (n, m) at the
    optimum (a strict minimum), and whatever numpy's eigenvalues say at arbitrary points."""
    p = oc.load_problem("car_tracking")
    coll = Collocation(p, resolve_settings(p, N=8))
    newton = NewtonContinuation(coll)
    sol = coll.solve()
    P = coll.nlp_arguments(p.x0)["p"]
    rng = np.random.default_rng(0)
    points = [(sol.nlp["x"], sol.nlp["lam_g"])] + [
        (sol.nlp["x"] + rng.normal(size=newton.n), 30 * rng.normal(size=newton.m)) for _ in range(4)]
    verdicts = []
    for k, (w, lam) in enumerate(points):
        assert newton._factorise(w, P, lam)
        upper = newton._K.toarray()
        K = upper + np.triu(upper, 1).T
        eig = np.linalg.eigvalsh(K)
        expected = int(np.sum(eig > 0)) == newton.n and int(np.sum(eig < 0)) == newton.m
        assert newton._inertia_ok() == expected, k
        verdicts.append(expected)
    assert verdicts[0] and not all(verdicts[1:])  # (the random points include saddles)


def test_a_continuation_that_does_not_converge_returns_none(car, monkeypatch):
    start = car.solve(x0=_x0(car, i2=2.9))
    newton = NewtonContinuation(car)
    monkeypatch.setattr(cont, "MAX_STEPS", 1)
    assert newton.solve(_x0(car, i2=3.1), start) is None
    monkeypatch.setattr(cont, "MAX_STEPS", 12)
    monkeypatch.setattr(NewtonContinuation, "_inertia_ok", lambda self: False)
    assert newton.solve(_x0(car, i2=3.1), start) is None  # converged, but not a certified minimum
    monkeypatch.undo()
    assert newton.solve(_x0(car, i2=3.1), start).status == "optimal"  # (after a failure: a fresh start)
    bad = type("Start", (), {"nlp": dict(start.nlp, x=np.full_like(start.nlp["x"], np.nan))})()
    assert newton.solve(_x0(car, i2=3.1), bad) is None  # a start that is not finite: no solution, no NaN


def test_where_it_cannot_serve():
    bounded = oc.load_problem("bryson_denham_bounded")
    coll = Collocation(bounded, resolve_settings(bounded, N=10))
    assert "bounded variables" in continuation_unavailable(coll)
    with pytest.raises(ValueError, match="Newton continuation: not for this NLP: .*bounded"):
        NewtonContinuation(coll)
    path = oc.load_problem("bryson_denham", {"constraints.path": ["x - 0.2"]})
    assert "path constraints" in continuation_unavailable(Collocation(path, resolve_settings(path, N=10)))
    car = oc.load_problem("car_tracking")
    assert "assembled" in continuation_unavailable(Collocation(car, resolve_settings(car, N=10),
                                                               derivatives="casadi"))
    assert continuation_unavailable(Collocation(car, resolve_settings(car, N=10))) is None


def test_a_start_from_another_nlp_is_refused(car):
    p = oc.load_problem("car_tracking")
    other = Collocation(p, resolve_settings(p, N=20)).solve()
    with pytest.raises(ValueError, match="another layout"):
        NewtonContinuation(car).solve(p.x0, other)
