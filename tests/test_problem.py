"""Problem files: built-ins, overrides, validation messages (issue 2, item 5-6)."""
import math

import numpy as np
import pytest

import ocp_chained as oc
from ocp_chained.problem import ProblemError
from ocp_chained.riccati import terminal_weight

BUILTINS = ["car_tracking", "chained_steering", "double_integrator_lqr", "ppr_tracking"]


def test_builtins_listed_and_load():
    names = oc.builtin_names("problems")
    assert set(BUILTINS) <= set(names) and names == sorted(names)
    for name in names:
        p = oc.load_problem(name)
        assert p.name == name and p.tf > p.t0
        assert p.dynamics.size1_in(1) == p.nx and p.dynamics.size1_in(2) == p.nu


def test_car_tracking_data():
    p = oc.load_problem("car_tracking")
    assert p.is_tracking and p.error == "group" and p.nx == 4
    assert np.allclose(p.x0, [-2, -1, math.pi, 0]) and p.tf == pytest.approx(20 * math.pi)
    assert np.allclose(np.diag(p.Q), [1, 1, 0, 0]) and np.allclose(np.diag(p.R), [20, 20])
    assert p.xf is None and terminal_weight(p) is None
    assert not p.uses_reference_state  # the group error system depends on u_d(t) only


def test_car_reference_endpoint_spec_check_5():
    """Integrating (eq. 2) with the §10.4 inputs: x_d(20 pi) ≈ [19.9994, 10.0122, 0, 0]."""
    p = oc.load_problem("car_tracking")
    xd = p.reference.xd([20 * math.pi])[0]
    assert np.abs(xd - [19.9994, 10.0122, 0.0, 0.0]).max() < 1e-3


def test_reference_values_do_not_depend_on_query_history():
    a = oc.load_problem("car_tracking").reference
    b = oc.load_problem("car_tracking").reference
    late = a.xd([150.0])  # forces integration beyond the horizon first
    t = np.linspace(0, 60, 7)
    assert np.array_equal(a.xd(t), b.xd(t))
    assert np.array_equal(late, b.xd([150.0]))


def test_ppr_initial_error_from_plant_at_rest():
    """Plant at rest at q = 0 maps to x = 0, so x~(0) = -x_d(0) (spec §9.6)."""
    p = oc.load_problem("ppr_tracking")
    assert np.allclose(p.x0, [0, -1, -1, 0, 0, -0.25])
    assert p.uses_reference_state  # x2 = x21 + x2d enters (eq. 4)


def test_ppr_error_dynamics_eq4():
    p = oc.load_problem("ppr_tracking")
    rng = np.random.default_rng(1)
    t = 0.7
    x, u = rng.normal(size=6), rng.normal(size=2)
    xd = p.reference_state([t])[0]
    u1d = -math.sin(t)  # (34) with r1 = a = 1
    x2 = x[2] + xd[2]
    expect = [x[1], u[0], x[3], u[1], x[5], x[2] * u1d + x2 * u[0]]
    assert np.allclose(np.array(p.dynamics(t, x, u, xd)).ravel(), expect, atol=1e-14)


def test_overrides_and_constant_expressions():
    p = oc.load_problem("chained_steering", {"horizon.tf": "2*pi", "boundary.xf": [0, 0, 2.5]})
    assert p.tf == pytest.approx(2 * math.pi) and p.xf[2] == 2.5
    p = oc.load_problem("car_tracking", {"mesh.N": 50})
    assert p.mesh == {"N": 50}


def test_matrix_weights_and_terminal():
    p = oc.load_problem("double_integrator_lqr")
    assert np.allclose(terminal_weight(p), [[2, 0.5], [0.5, 1]])
    p = oc.load_problem("double_integrator_lqr", {"cost.Q": [[1, 0.2], [0.2, 1]]})
    assert p.Q[0, 1] == 0.2


def _load(overrides, name="chained_steering"):
    return oc.load_problem(name, overrides)


@pytest.mark.parametrize("overrides, field", [
    ({"cost.Rr": [1, 1]}, "cost.Rr"),                         # unknown key (typo)
    ({"horizon.tff": 2}, "horizon.tff"),
    ({"modle": {}}, "modle"),
    ({"cost.Q": [1, 1]}, "cost.Q"),                           # wrong dimension
    ({"boundary.x0": [0, 0]}, "boundary.x0"),
    ({"cost.R": [[1, 2], [3, 1]]}, "cost.R"),                 # not symmetric
    ({"cost.Q": [1, -1, 0]}, "cost.Q"),                       # indefinite
    ({"cost.R": [1, -1]}, "cost.R"),                          # R not positive definite
    ({"cost.R": [1, 0]}, "cost.R"),
    ({"horizon.tf": 0}, "horizon.tf"),                        # tf <= t0
    ({"horizon.tf": -1}, "horizon.tf"),
    ({"boundary.x0": [0, float("nan"), 0]}, "boundary.x0[1]"),  # non-finite
    ({"boundary.x0": [0, float("inf"), 0]}, "boundary.x0[1]"),
    ({"horizon.tf": "1/0"}, "horizon.tf"),
    ({"model.kind": "bicycle"}, "model.kind"),                # unknown model kind
    ({"model.params": {"m": 3}}, "model.params.m"),
    ({"model.params": {"n": 2}}, "model.params.n"),
    ({"cost.terminal": "final"}, "cost.terminal"),
    ({"horizon.tf": True}, "horizon.tf"),
    ({"mesh.N": 0}, "mesh.N"),
    ({"mesh.scheme": "euler"}, "mesh.scheme"),
    ({"mesh.degree": 12}, "mesh.degree"),
    ({"bounds.u_min": [1, 1], "bounds.u_max": [0, 0]}, "bounds.u_max"),
    ({"model.error": "group"}, "model.error"),                # not a tracking problem
    ({"boundary.x0": "zeros"}, "boundary.x0"),
])
def test_validation_names_the_field(overrides, field):
    with pytest.raises(ProblemError) as info:
        _load(overrides)
    assert str(info.value).startswith(field), str(info.value)


def test_missing_required_keys():
    data = {"model": {"kind": "chained"}, "horizon": {"tf": 1}, "boundary": {"x0": [0, 0, 0]},
            "cost": {"R": [1, 1]}}
    assert oc.load_problem(data).nx == 3
    for table, key in [("", "model"), ("horizon", "tf"), ("cost", "R"), ("model", "kind")]:
        broken = {k: dict(v) for k, v in data.items()}
        (broken if not table else broken[table]).pop(key)
        with pytest.raises(ProblemError, match=f"^{(table + '.') if table else ''}{key}: missing"):
            oc.load_problem(broken)


def test_tracking_specific_errors():
    with pytest.raises(ProblemError, match="^reference.u"):
        _load({"reference.u": ["sin(t)"]}, "car_tracking")
    with pytest.raises(ProblemError, match=r"^reference.u\[1\]"):
        _load({"reference.u": ["sin(t)", "cos(s)"]}, "car_tracking")
    with pytest.raises(ProblemError, match="^model.error"):
        _load({"model.error": "lie"}, "car_tracking")
    with pytest.raises(ProblemError, match="^boundary.x0"):
        _load({"boundary.plant_x0": [0, 0, 0, 0]}, "car_tracking")


def test_custom_model_errors():
    with pytest.raises(ValueError, match=r"^model.dynamics\[0\].*position"):
        _load({"model.dynamics": ["__import__('os').system('touch X')", "a"]}, "double_integrator_lqr")
    with pytest.raises(ValueError, match="^model.dynamics"):
        _load({"model.dynamics": ["w"]}, "double_integrator_lqr")
    with pytest.raises(ValueError, match="^model.states"):
        _load({"model.states": ["p", "p"]}, "double_integrator_lqr")


def test_physical_model_must_map_to_the_model():
    with pytest.raises(ProblemError, match="^physical.kind"):
        _load({"physical": {"kind": "ppr"}}, "car_tracking")


def test_custom_model_with_params_and_time():
    data = {"model": {"kind": "custom", "states": ["x"], "inputs": ["u"],
                      "dynamics": ["-k*x + sin(t)*u"], "params": {"k": "2*pi"}},
            "horizon": {"tf": 1}, "boundary": {"x0": [1]}, "cost": {"R": [1]}}
    p = oc.load_problem(data)
    assert float(p.dynamics(0.5, 1.0, 2.0, [])) == pytest.approx(-2 * math.pi + 2 * math.sin(0.5))


@pytest.mark.parametrize("name,key,shift", [("car_tracking", "x0", 0.3), ("ppr_tracking", "model_x0", 0.1),
                                            ("bryson_denham", "x0", 0.05)])
def test_with_initial_equals_with_overrides(name, key, shift):
    p = oc.load_problem(name)
    value = [(float(v) if isinstance(v, (int, float)) else 0.0) + shift for v in p.source_data["boundary"][key]]
    fast, full = p.with_initial({f"boundary.{key}": value}), p.with_overrides({f"boundary.{key}": value})
    assert np.array_equal(fast.x0, full.x0) and fast.to_json() == full.to_json()
    assert np.array_equal(p.x0, oc.load_problem(name).x0)  # the original is unchanged


def test_with_initial_checks_like_a_problem_file():
    p = oc.load_problem("bryson_denham_bounded")
    with pytest.raises(ProblemError, match="boundary.x0"):
        p.with_initial({"boundary.x0": [1.0, 1.0]})  # above the state bound x <= 1/9
    with pytest.raises(ProblemError, match="boundary.x0"):
        p.with_initial({"boundary.x0": [0.0]})
    with pytest.raises(ValueError, match="cost.Q: not an initial-state key"):
        p.with_initial({"cost.Q": [1, 1]})
