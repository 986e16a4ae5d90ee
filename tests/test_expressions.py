"""Tests for the safe expression compiler :mod:`ocp_chained.expressions`."""
import math
import re
import types

import casadi as ca
import numpy as np
import pytest

from ocp_chained import expressions
from ocp_chained.expressions import (FUNCTIONS, ExpressionError, check_names,
                                     compile_expression, compile_expressions, constant)

X, T = ca.SX.sym("x"), ca.SX.sym("t")
SYMBOLS = {"x": X, "t": T, "a": ca.SX.sym("a"), "b": ca.SX.sym("b")}
FIELD = "model.dynamics[0]"


def evaluate(text, x=0.3, t=-0.7):
    """Compile ``text`` over ``x`` and ``t`` and evaluate it through a casadi Function."""
    f = ca.Function("f", [X, T], [compile_expression(text, {"x": X, "t": T}, FIELD)])
    return float(f(x, t))


NUMPY = {"sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log,
         "sqrt": np.sqrt, "abs": np.abs, "tanh": np.tanh, "atan": np.arctan,
         "sinh": np.sinh, "cosh": np.cosh}


def test_function_whitelist_is_exact():
    assert sorted(FUNCTIONS) == sorted([*NUMPY, "atan2"])


@pytest.mark.parametrize("name", sorted(NUMPY))
@pytest.mark.parametrize("x", [0.3, 1.7])
def test_unary_functions_match_numpy(name, x):
    assert evaluate(f"{name}(x)", x=x) == pytest.approx(NUMPY[name](x), rel=1e-14)
    assert constant(f"{name}({x})", "c") == pytest.approx(NUMPY[name](x), rel=1e-14)


@pytest.mark.parametrize("x, t", [(0.3, -0.7), (-1.0, -2.0), (2.0, 0.5)])
def test_atan2_matches_numpy(x, t):
    assert evaluate("atan2(x, t)", x, t) == pytest.approx(np.arctan2(x, t), rel=1e-14)


def test_abs_of_negative():
    assert evaluate("abs(x)", x=-2.5) == 2.5


@pytest.mark.parametrize("text, expected", [
    ("2^3^2", 512.0), ("2**3**2", 512.0), ("2^3**2", 512.0), ("(2^3)^2", 64.0),
    ("-2^2", -4.0), ("-2**2", -4.0), ("(-2)^2", 4.0), ("2**-1", 0.5), ("2^-1", 0.5),
    ("2^-2^2", 0.0625), ("1-2-3", -4.0), ("8/4/2", 1.0), ("2*3^2", 18.0),
    ("1+2*3", 7.0), ("(1+2)*3", 9.0), ("-3*-2", 6.0), ("--3", 3.0), ("+-+3", -3.0),
    ("2*-3", -6.0), ("1 - -1", 2.0), ("6/2*3", 9.0), ("2^2*3", 12.0), ("-2^-2", -0.25),
    ("sin(pi/2)^2", 1.0), ("atan2(1, 1)*4", math.pi), ("pi", math.pi),
])
def test_precedence_and_associativity(text, expected):
    assert constant(text, "c") == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("text, expected", [
    ("1e-3", 1e-3), ("2.5E+4", 2.5e4), (".5", 0.5), ("5.", 5.0), ("1.5e2", 150.0),
    ("3E2", 300.0), ("007", 7.0), ("1.e1", 10.0), (".5e-1", 0.05), ("12345678901234567890", 1.2345678901234567e19),
])
def test_numbers(text, expected):
    assert constant(text, "c") == expected


def test_symbols_through_casadi_function():
    expr = compile_expression("x*sin(t)", SYMBOLS, FIELD)
    assert isinstance(expr, ca.SX) and expr.shape == (1, 1)
    f = ca.Function("f", [X, T], [expr])
    assert float(f(2.0, 0.5)) == pytest.approx(2.0 * math.sin(0.5), rel=1e-15)


def test_power_with_symbols_and_whitespace():
    assert evaluate(" -x ^ 2 +\n\t2**-t ", x=3.0, t=1.0) == pytest.approx(-9.0 + 0.5)


def test_numbers_become_sx_constants():
    expr = compile_expression("1 + 2", {}, FIELD)
    assert isinstance(expr, ca.SX) and expr.shape == (1, 1) and expr.is_constant()
    assert float(ca.evalf(expr)) == 3.0


def test_e_is_an_ordinary_name():
    e = ca.SX.sym("e")
    expr = compile_expression("2*e", {"e": e}, FIELD)
    assert float(ca.Function("f", [e], [expr])(1.5)) == 3.0
    with pytest.raises(ExpressionError, match="unknown name 'e' at position 0"):
        compile_expression("e", {}, FIELD)


def test_compile_expressions_column():
    col = compile_expressions(["x", "2*t", "1"], SYMBOLS, "model.dynamics")
    assert isinstance(col, ca.SX) and col.shape == (3, 1)
    assert ca.Function("f", [X, T], [col])(1.0, 2.0).full().ravel().tolist() == [1, 4, 1]
    assert compile_expressions([], SYMBOLS, "model.dynamics").shape == (0, 1)


def test_compile_expressions_names_the_index():
    with pytest.raises(ExpressionError, match=r"^model\.dynamics\[1\]: unknown name 'y'"):
        compile_expressions(["x", "y"], SYMBOLS, "model.dynamics")


@pytest.mark.parametrize("texts", ["x", None, 3, {"x": 1}])
def test_compile_expressions_needs_a_list(texts):
    with pytest.raises(ExpressionError, match="model.dynamics: expected a list"):
        compile_expressions(texts, SYMBOLS, "model.dynamics")


@pytest.mark.parametrize("text", [1, 2.5, None, b"x", ["x"]])
def test_compile_expression_needs_a_string(text):
    with pytest.raises(ExpressionError, match=re.escape(f"{FIELD}: expected an expression string")):
        compile_expression(text, SYMBOLS, FIELD)


def test_deep_nesting_within_limit_compiles():
    depth = expressions.MAX_DEPTH - 1
    assert constant("(" * depth + "1" + ")" * depth, "c") == 1.0
    expected = 0.0
    for _ in range(depth):
        expected = 1 + 2 * math.sin(expected)
    text = "1+2*sin(" * depth + "0" + ")" * depth
    assert constant(text, "c") == pytest.approx(expected, rel=1e-14)


# (text, offending token, position); position None where the error has no position.
HOSTILE = [
    ("a.b", "'.'", 1),
    ("x.__class__", "'.'", 1),
    ("foo(x)", "'foo'", 0),
    ("__import__('os')", "'__import__'", 0),
    ("__import__('os').system('x')", "'__import__'", 0),
    ("eval('1')", "'eval'", 0),
    ("exec('1')", "'exec'", 0),
    ("open('f')", "'open'", 0),
    ("pi(1)", "'pi'", 0),
    ("x(1)", "'x'", 0),
    ("x[0]", "'['", 1),
    ("lambda: 1", "'lambda'", 0),
    ("'abc'", "\"'\"", 0),
    ('"abc"', "'\"'", 0),
    ("__builtins__", "'__builtins__'", 0),
    ("x + __builtins__", "'__builtins__'", 4),
    ("y", "'y'", 0),
    ("sin(y)", "'y'", 4),
    ("1, 2", "','", 1),
    ("(1, 2)", "','", 2),
    ("x; x", "';'", 1),
    ("x = 1", "'='", 2),
    ("x == 1", "'='", 2),
    ("x @ x", "'@'", 2),
    ("`x`", "'`'", 0),
    ("x # comment", "'#'", 2),
    ("x % 2", "'%'", 2),
    ("x & 1", "'&'", 2),
    ("{x}", "'{'", 0),
    ("\\x", "'\\\\'", 0),
    ("", "end of input", 0),
    ("   ", "end of input", 3),
    ("(x", "end of input", 2),
    ("x)", "')'", 1),
    ("((x)", "end of input", 4),
    ("(x))", "')'", 3),
    ("()", "')'", 1),
    ("1+", "end of input", 2),
    ("x*", "end of input", 2),
    ("x^", "end of input", 2),
    ("x**", "end of input", 3),
    ("x***2", "'*'", 3),
    ("x^^2", "'^'", 2),
    ("*x", "'*'", 0),
    ("1 2", "'2'", 2),
    ("x t", "'t'", 2),
    ("2x", "'x'", 1),
    ("2(x)", "'('", 1),
    ("(x)(t)", "'('", 3),
    ("1.2.3", "'.3'", 3),
    ("1e", "'e'", 1),
    ("1e999", "'1e999'", 0),
    ("é", "'é'", 0),
    ("xé", "'é'", 1),
    ("\u00e9t\u00e9", "'é'", 0),
    ("\u0663", "'\u0663'", 0),  # Arabic-Indic digit three
    ("1\u00a0+ 1", "'\\xa0'", 1),  # no-break space
    ("True", "'True'", 0),
    ("None", "'None'", 0),
    ("import os", "'import'", 0),
    ("if", "'if'", 0),
    ("x if x else t", "'if'", 2),
    ("1if 1else 2", "'if'", 1),
    ("sin", "end of input", 3),
    ("sin + 1", "'+'", 4),
    ("sin()", "'sin'", 0),
    ("sin(x, t)", "'sin'", 0),
    ("atan2(x)", "'atan2'", 0),
    ("atan2(x, t, x)", "'atan2'", 0),
    ("atan2(x,)", "')'", 8),
    ("sin(,x)", "','", 4),
    ("1" * 10001, None, None),
    ("(" * 300 + "1" + ")" * 300, "'('", 100),
    ("-" * 300 + "1", "'-'", 100),
    ("2^" * 300 + "2", "'2'", 200),
    ("sin(" * 300 + "1" + ")" * 300, "'sin'", 400),
]


@pytest.mark.parametrize("text, token, position", HOSTILE,
                         ids=[repr(h[0])[:40] for h in HOSTILE])
def test_hostile_input_is_rejected(text, token, position):
    with pytest.raises(ExpressionError) as info:
        compile_expression(text, SYMBOLS, FIELD)
    message = str(info.value)
    assert message.startswith(f"{FIELD}: ")
    if position is None:
        assert "10000" in message
    else:
        assert f"{token} at position {position}" in message


def test_long_input_message():
    with pytest.raises(ExpressionError, match=r"10001 characters long, the limit is 10000"):
        compile_expression("x+" * 5000 + "x", SYMBOLS, FIELD)
    assert compile_expression("x+" * 4999 + "x", SYMBOLS, FIELD).shape == (1, 1)


def test_deep_nesting_message_is_clear():
    with pytest.raises(ExpressionError, match="nesting limit of 100 levels exceeded"):
        compile_expression("(" * 5000 + ")" * 5000, SYMBOLS, FIELD)


@pytest.mark.parametrize("template", [
    "__import__('os').system('touch {path}')",
    "__import__(\"os\").system(\"touch {path}\")",
    "open('{path}', 'w').write('x')",
    "exec(\"open('{path}','w')\")",
    "x + __import__('os').system('touch {path}')",
    "[c for c in ().__class__.__base__.__subclasses__()]",
])
def test_nothing_is_executed(tmp_path, template):
    path = tmp_path / "ocp_pwned_XYZ"
    for call in (lambda s: compile_expression(s, SYMBOLS, FIELD), lambda s: constant(s, FIELD)):
        with pytest.raises(ExpressionError, match="position"):
            call(template.format(path=path))
    assert not path.exists()


def _code_objects(code):
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _code_objects(const)


def test_module_does_not_use_eval_exec_compile_or_ast():
    functions = [v for v in vars(expressions).values() if isinstance(v, types.FunctionType)]
    functions += [v for cls in (expressions._Parser,) for v in vars(cls).values()
                  if isinstance(v, types.FunctionType)]
    names = {n for f in functions for code in _code_objects(f.__code__) for n in code.co_names}
    assert not names & {"eval", "exec", "compile", "literal_eval", "__import__", "ast"}
    assert "ast" not in vars(expressions)


@pytest.mark.parametrize("value, expected", [
    ("20*pi", 20 * math.pi), ("-pi/2", -math.pi / 2), ("sqrt(2)/2", math.sqrt(2) / 2),
    (3, 3.0), (2.5, 2.5), (-1, -1.0), (np.float64(1.5), 1.5), ("1e-3", 1e-3),
])
def test_constant(value, expected):
    result = constant(value, "bounds.u_max")
    assert type(result) is float and result == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, "1/0", "-1/0", "log(0)",
                                   "sqrt(-1)", "exp(1000)", "0/0"])
def test_constant_rejects_non_finite(value):
    with pytest.raises(ExpressionError, match="bounds.u_max: .*not finite"):
        constant(value, "bounds.u_max")


@pytest.mark.parametrize("value", [True, False, None, [1], {"a": 1}, b"1", 1j])
def test_constant_rejects_other_types(value):
    with pytest.raises(ExpressionError,
                       match="bounds.u_max: expected a number or a constant expression string"):
        constant(value, "bounds.u_max")


@pytest.mark.parametrize("value, token", [("x", "'x'"), ("2*t", "'t'"), ("e", "'e'"),
                                          ("pi.real", "'.'")])
def test_constant_rejects_names(value, token):
    with pytest.raises(ExpressionError, match=f"bounds.u_max: .*{token} at position"):
        constant(value, "bounds.u_max")


def test_check_names_accepts_identifiers():
    check_names(["x", "theta_1", "_v", "e", "E", "lambda", "if"], "model.states")
    check_names({}, "model.states")


@pytest.mark.parametrize("name", ["sin", "atan2", "pi", "1x", "x y", "x.y", "", "é",
                                  "x-1", 3, None])
def test_check_names_rejects_invalid(name):
    with pytest.raises(ValueError, match=f"model.states: invalid name.*{name!r}") as info:
        check_names(["x", name], "model.states")
    assert not isinstance(info.value, ExpressionError)


def test_check_names_rejects_duplicates():
    with pytest.raises(ValueError, match=r"model.states: name\(s\) \['x'\] declared more"):
        check_names(["x", "t", "x"], "model.states")


def test_compile_expression_checks_symbol_names():
    with pytest.raises(ValueError, match=r"model.dynamics\[0\]: invalid name.*'pi'"):
        compile_expression("pi", {"pi": ca.SX.sym("p")}, FIELD)
    with pytest.raises(ValueError, match="invalid name.*'sin'"):
        compile_expression("1", {"sin": ca.SX.sym("s")}, FIELD)


def test_compile_expression_requires_scalar_symbols():
    with pytest.raises(ValueError, match=r"symbol\(s\) \['v'\] are not scalar"):
        compile_expression("1", {"v": ca.SX.sym("v", 2)}, FIELD)
