"""Fixed-step sampled-data simulator (order of operations, RK4 + ZOH, divergence), the
[simulation] and [output_reference] tables, the segment optimum and the sampled comparison."""
import json

import casadi as ca
import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.cli import main
from ocp_chained.compare_sampled import compare_sampled, segment_problem
from ocp_chained.laws import FeedbackLaw, Observer
from ocp_chained.problem import ProblemError
from ocp_chained.sampled import SampledSimulator, simulate_sampled


def _scalar_problem(**sim):
    return oc.load_problem({
        "model": {"kind": "custom", "states": ["x"], "inputs": ["u"], "dynamics": ["-x + u"]},
        "horizon": {"tf": 1.0}, "boundary": {"x0": [1.0]}, "cost": {"Q": [2.0], "R": [3.0]},
        "simulation": {"integrator": "fixed", "h": 0.01, "output_dt": 0.01, **sim}})


def _observer_law(problem):
    """u = -xhat, xhat' = x - xhat: the order of operations shows in the first steps."""
    t, x, xh, xd, u = (ca.SX.sym(n, k) for n, k in (("t", 1), ("x", 1), ("xhat", 1), ("xd", 0), ("u", 1)))
    fn = ca.Function("law", [t, x, xh, xd], [-xh])
    obs = Observer(ca.Function("obs", [t, xh, x, u], [x - xh]), np.zeros(1), ca.Function("e", [t, xh, x], [x]))
    return FeedbackLaw("toy", "toy", fn, {}, obs)


def test_order_of_operations_zoh_rk4_and_cost():
    p = _scalar_problem()
    tr = simulate_sampled(p, _observer_law(p), jit=False)
    h = 0.01
    x, xh, J = 1.0, 0.0, 0.0
    for k in range(100):
        u = -xh                                   # u from the current observer state
        np.testing.assert_allclose([tr.x[k, 0], tr.u[k, 0], tr.xhat[k, 0], tr.running_cost[k]],
                                   [x, u, xh, J], rtol=1e-9, atol=1e-12)
        xh = xh + h * (x - xh)                    # Euler observer with the sampled x
        e = np.exp(-h)                            # exact ZOH step of x' = -x + u, and its cost
        x_new = x * e + u * (1 - e)
        c = x - u                                 # x(s) = u + c e^{-s}
        J += 0.5 * (2.0 * (u * u * h + 2 * u * c * (1 - e) + c * c * (1 - e * e) / 2) + 3.0 * u * u * h)
        x = x_new
    assert tr.status == "ok" and tr.steps == 100 and tr.t[-1] == pytest.approx(1.0)


def test_open_loop_phase_and_output_grid_invariance():
    p = _scalar_problem(open_loop_until=0.25)
    law = _observer_law(p)
    tr = simulate_sampled(p, law, jit=False)
    assert np.all(tr.u[tr.t < 0.25 - 1e-12] == 0.0) and np.any(tr.u[tr.t > 0.26] != 0.0)
    coarse = simulate_sampled(p, law, output_dt=0.1)     # same steps, fewer samples (JIT when a compiler is found)
    idx = [int(round(t / 0.01)) for t in coarse.t]
    np.testing.assert_allclose(coarse.x, tr.x[idx], rtol=1e-13, atol=1e-15)
    assert coarse.total_variation == pytest.approx(tr.total_variation, rel=1e-12)
    assert np.allclose(coarse.x_peak[0], np.abs(tr.x[:10]).max(axis=0))


def test_non_finite_law_output_stops_the_run_with_its_time():
    p = _scalar_problem()
    t, x, xh, xd = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("xhat", 0), ca.SX.sym("xd", 0)
    law = FeedbackLaw("bad", "bad", ca.Function("law", [t, x, xh, xd], [ca.log(0.255 - t)]), {})
    tr = simulate_sampled(p, law, jit=False)
    assert tr.status == "diverged" and tr.diverged_at == pytest.approx(0.26)
    assert np.all(np.isfinite(tr.x)) and tr.t[-1] <= 0.26 and tr.cost == float("inf")


@pytest.mark.parametrize("sets,field", [
    ({"simulation.h": 0}, "simulation.h"),
    ({"simulation.h": -1e-4}, "simulation.h"),
    ({"simulation.h": 5.0}, "simulation.h"),
    ({"simulation.h": 7e-4}, "simulation.h"),           # 41 s is not a whole number of steps
    ({"simulation.integrator": "euler"}, "simulation.integrator"),
    ({"simulation.optimum_until": 50}, "simulation.optimum_until"),
    ({"simulation.stepsize": 1}, "simulation.stepsize"),
    ({"output_reference.times": [1, 11]}, "output_reference.times"),
    ({"output_reference.state": "x9"}, "output_reference.state"),
    ({"output_reference.rate": "x2"}, "output_reference.rate"),
    ({"output_reference.type": "ramp"}, "output_reference.type"),
    ({"output_reference.transition": -1}, "output_reference.transition"),
])
def test_bad_simulation_and_reference_input_name_the_field(sets, field):
    with pytest.raises(ProblemError) as exc:
        oc.load_problem("ballbeam_regulation", sets)
    assert exc.value.field == field


def test_cli_exit_2_for_bad_input(capsys):
    assert main(["compare", "ballbeam_regulation", "--set", "simulation.h=0", "--out", "/nonexistent"]) == 2
    err = capsys.readouterr().err
    assert "simulation.h" in err and len(err.strip().splitlines()) == 1
    assert main(["compare", "msd_regulation", "--set", "output_reference.transition=0",
                 "--laws", "st_observer", "--out", "/nonexistent"]) == 2
    err = capsys.readouterr().err
    assert "output_reference.transition" in err and len(err.strip().splitlines()) == 1


def test_show_resolves_the_new_tables(capsys):
    assert main(["show", "msd_tracking"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["simulation"] == {"integrator": "fixed", "h": 1e-4, "open_loop_until": 0.5, "output_dt": 1e-3,
                                  "divergence_limit": 1e6, "optimum_until": 10.0}
    assert data["output_reference"]["type"] == "sine" and data["output_reference"]["fade"] == 2.0


def test_references_are_c2_with_exact_derivatives():
    p = oc.load_problem("ballbeam_regulation")
    ref = p.output_reference
    assert ref.smoothness == 2
    t = np.linspace(0.0, 41.0, 8201)
    Y = ref.values(t)
    # derivatives consistent with finite differences, continuous at the transition ends
    np.testing.assert_allclose(np.gradient(Y[:, 0], t), Y[:, 1], atol=2e-5)
    np.testing.assert_allclose(np.gradient(Y[:, 1], t), Y[:, 2], atol=3e-4)
    for tk in (1.0, 5.0, 11.0, 15.0):
        lo, hi = ref.values([tk - 1e-9, tk + 1e-9])
        assert np.abs(hi - lo).max() < 1e-7
    level = ref.values([8.0, 13.0])[:, 0]  # on the plateaus: the levels themselves
    assert level[0] == pytest.approx(0.1) and level[1] == pytest.approx(0.0, abs=1e-15)
    sine = oc.load_problem("ballbeam_tracking").output_reference
    v = sine.values([0.5, 3.0, 20.0])
    assert v[0, 0] == 0.0 and v[1, 0] == pytest.approx(0.1 * np.sin(1.0)) and v[2, 1] == pytest.approx(0.05 * np.cos(9.5))


@pytest.mark.parametrize("name", ["ballbeam_regulation", "ballbeam_tracking", "msd_regulation", "msd_tracking"])
def test_segment_optimum_and_law_costs(name):
    p = oc.load_problem(name)
    comp = compare_sampled(p, sample_times=())
    opt = comp.optimal
    assert opt.status == "optimal" and comp.segment.tf == 10.0
    conv = opt.convergence
    assert conv["relative_error_estimate"] <= 1e-6       # the certificate: J*'s estimated error (Richardson)
    assert abs(conv["cost"][-1] - conv["cost"][-2]) <= 1e-4 * abs(conv["cost"][-1])   # N/2 and N agree
    for res in comp.laws.values():
        m = res.metrics
        if m["status"] == "ok" or m["diverged_at"] > comp.segment.tf:
            assert m["segment_cost"] >= opt.cost
            assert m["gap"] == pytest.approx(m["segment_cost"] / opt.cost - 1)
        else:
            assert m["gap"] is None and m["segment_cost"] is None
    assert set(comp.laws) >= {"st_observer", "st_state_feedback", "st_observer_no_z2"}
    # the segment problem is the same problem on [0, 10]
    seg = segment_problem(p)
    assert seg.tf == 10.0 and np.array_equal(seg.Q, p.Q) and seg.output_reference.params == p.output_reference.params


def test_report_of_a_sampled_comparison(tmp_path):
    p = oc.load_problem("msd_regulation", {"horizon.tf": 12.0, "output_reference.levels": [0.0, 0.01],
                                           "output_reference.times": [1.0]})
    comp = compare_sampled(p, laws=["st_observer", "st_state_feedback"], sample_times=(1e-4, 1e-3))
    path = oc.report(comp, tmp_path)
    page = path.read_text()
    for key in ("Sample-time study", "st_observer", "J on segment", "[MPE 2014] Fig. 5", "Observer errors"):
        assert key in page
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert data["kind"] == "sampled" and set(data["sample_study"]["st_observer"]) == {"0.0001", "0.001"}
    coarse = data["sample_study"]["st_observer"]["0.001"]["segments"][0]["residual"]
    fine = data["sample_study"]["st_observer"]["0.0001"]["segments"][0]["residual"]
    assert coarse > 5 * fine
    assert sorted(f.name for f in tmp_path.glob("*.png")) == [
        "figure01_output.png", "figure02_error_control.png", "figure03_observers.png", "figure04_cost.png",
        "figure05_sample_time.png"]


def test_simulator_refuses_bad_h_directly():
    p = oc.load_problem("msd_regulation")
    law = oc.laws.make_law("st_observer", p)
    for h in (0.0, 10.0):
        with pytest.raises(ValueError, match="simulation.h"):
            SampledSimulator(p, law, h=h)
