"""Safe compilation of user expression strings into CasADi SX.

Problem files written by users carry expressions as strings (dynamics, costs, bounds).
This module turns them into CasADi SX with a hand-written tokenizer and a
recursive-descent parser; nothing is ever passed to ``eval``, ``exec`` or the
``ast`` module, so the accepted language is exactly the grammar below::

    expression := term (("+" | "-") term)*
    term       := unary (("*" | "/") unary)*
    unary      := ("+" | "-") unary | primary (("^" | "**") unary)?
    primary    := NUMBER | NAME | FUNCTION "(" arguments ")" | "(" expression ")"
    arguments  := expression ("," expression)*

* ``NUMBER`` is an integer, a decimal or a scientific literal: ``3``, ``2.5``, ``.5``,
  ``1e-3``, ``2.5E+4``; it must be finite.
* ``NAME`` is an ASCII identifier declared by the caller in ``symbols``, or ``pi``.
  ``e`` is not special.
* ``FUNCTION`` is one of :data:`FUNCTIONS`, called with its exact number of arguments
  (``atan2`` takes two, the others one).
* ``^`` and ``**`` both mean power. Power is right-associative and binds tighter than a
  unary sign on its left, while its exponent may carry a sign: ``2^3^2`` is ``2^(3^2)``,
  ``-x^2`` is ``-(x^2)`` and ``2^-1`` is ``0.5``.
* Whitespace separates tokens and is otherwise ignored. Input is limited to
  :data:`MAX_LENGTH` characters and :data:`MAX_DEPTH` levels of nesting.

Anything else is rejected with an :class:`ExpressionError` naming the field, the
offending token and its 0-based character position.
"""
from __future__ import annotations

import collections

import math
import numbers
import operator
import re
from dataclasses import dataclass

import casadi as ca

__all__ = ["ExpressionError", "FUNCTIONS", "compile_expression", "compile_expressions",
           "constant", "check_names"]

_FUNCTIONS = {
    "sin": (ca.sin, 1), "cos": (ca.cos, 1), "tan": (ca.tan, 1), "exp": (ca.exp, 1),
    "log": (ca.log, 1), "sqrt": (ca.sqrt, 1), "abs": (ca.fabs, 1), "tanh": (ca.tanh, 1),
    "atan": (ca.atan, 1), "atan2": (ca.atan2, 2), "sinh": (ca.sinh, 1),
    "cosh": (ca.cosh, 1),
}
FUNCTIONS = tuple(_FUNCTIONS)
"""Names of the functions an expression may call."""

MAX_LENGTH = 10000
"""Longest accepted expression, in characters."""

MAX_DEPTH = 100
"""Deepest accepted nesting of parentheses, calls, signs and powers."""

_SUM = {"+": operator.add, "-": operator.sub}
_PRODUCT = {"*": operator.mul, "/": operator.truediv}
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*", re.ASCII)
_TOKEN = re.compile(
    r"(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    rf"|(?P<name>{_NAME.pattern})"
    r"|(?P<op>\*\*|[-+*/^(),])"
    r"|(?P<bad>\S)",
    re.ASCII,
)


class ExpressionError(ValueError):
    """An expression string, or a constant, that is not accepted."""


@dataclass(frozen=True)
class _Token:
    kind: str  # "number", "name", "op", "bad" or "end"
    text: str
    pos: int


def _tokenize(text: str) -> list[_Token]:
    """Split ``text`` into tokens; unknown characters become ``bad`` tokens."""
    tokens = [_Token(m.lastgroup, m.group(), m.start()) for m in _TOKEN.finditer(text)]
    return tokens + [_Token("end", "", len(text))]


def _excerpt(text: str, pos: int, width: int = 60) -> str:
    """Return the part of ``text`` around ``pos`` to quote in an error message."""
    start, stop = max(0, pos - width), pos + width
    return ("..." if start else "") + text[start:stop] + ("..." if stop < len(text) else "")


class _Parser:
    """Recursive-descent parser building SX while it reads one expression."""

    def __init__(self, text: str, symbols: dict, field: str):
        self.text, self.symbols, self.field = text, symbols, field
        self.tokens = _tokenize(text)
        self.index = 0
        self.depth = 0

    @property
    def token(self) -> _Token:
        return self.tokens[self.index]

    def error(self, what: str, token: _Token) -> ExpressionError:
        shown = "end of input" if token.kind == "end" else repr(token.text)
        return ExpressionError(f"{self.field}: {what} {shown} at position {token.pos} "
                               f'in "{_excerpt(self.text, token.pos)}"')

    def advance(self) -> _Token:
        token = self.token
        self.index += 1
        return token

    def accept(self, *ops: str) -> _Token | None:
        if self.token.kind == "op" and self.token.text in ops:
            return self.advance()
        return None

    def expect(self, op: str) -> None:
        if not self.accept(op):
            raise self.error(f"expected '{op}' but found", self.token)

    def parse(self) -> ca.SX:
        value = self.expression()
        if self.token.kind != "end":
            raise self.error("unexpected", self.token)
        return value

    def expression(self) -> ca.SX:
        """Parse a left-associative chain of ``+`` and ``-``."""
        left = self.term()
        while op := self.accept(*_SUM):
            left = _SUM[op.text](left, self.term())
        return left

    def term(self) -> ca.SX:
        """Parse a left-associative chain of ``*`` and ``/``."""
        left = self.unary()
        while op := self.accept(*_PRODUCT):
            left = _PRODUCT[op.text](left, self.unary())
        return left

    def unary(self) -> ca.SX:
        """Parse signs and powers; every level of nesting passes through here once."""
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.error(f"nesting limit of {MAX_DEPTH} levels exceeded by", self.token)
        try:
            if sign := self.accept("+", "-"):
                operand = self.unary()
                return -operand if sign.text == "-" else operand
            base = self.primary()
            return ca.power(base, self.unary()) if self.accept("^", "**") else base
        finally:
            self.depth -= 1

    def primary(self) -> ca.SX:
        """Parse a number, a name, a call or a parenthesised expression."""
        token = self.advance()
        if token.kind == "number":
            value = float(token.text)
            if not math.isfinite(value):
                raise self.error("number out of range", token)
            return ca.SX(value)
        if token.kind == "name":
            return self.call(token) if token.text in _FUNCTIONS else self.name(token)
        if token.kind == "op" and token.text == "(":
            value = self.expression()
            self.expect(")")
            return value
        raise self.error("unexpected", token)

    def name(self, token: _Token) -> ca.SX:
        """Resolve a name that is not a function: ``pi`` or a declared symbol."""
        if self.token.kind == "op" and self.token.text == "(":
            raise self.error("unknown function", token)
        if token.text == "pi":
            return ca.SX(math.pi)
        if token.text not in self.symbols:
            raise self.error("unknown name", token)
        return self.symbols[token.text]

    def call(self, token: _Token) -> ca.SX:
        """Parse the argument list of a whitelisted function and apply it."""
        function, arity = _FUNCTIONS[token.text]
        self.expect("(")
        args = []
        if not self.accept(")"):
            args.append(self.expression())
            while self.accept(","):
                args.append(self.expression())
            self.expect(")")
        if len(args) != arity:
            raise self.error(f"wrong number of arguments ({len(args)}, expected {arity}) "
                             "for", token)
        return function(*args)


def check_names(names, field: str) -> None:
    """Check names a caller declares for use in expressions.

    Parameters
    ----------
    names : iterable of str
        Declared names, e.g. state, input and parameter names.
    field : str
        Where the names come from, used in the error message.

    Raises
    ------
    ValueError
        If a name is not an ASCII identifier, is a function name or ``pi``, or is
        declared twice. The message lists every offending name.
    """
    names = list(names)
    invalid = [n for n in names if not (isinstance(n, str) and _NAME.fullmatch(n))
               or n in _FUNCTIONS or n == "pi"]
    if invalid:
        raise ValueError(f"{field}: invalid name(s) {invalid}: names must be ASCII "
                         f"identifiers other than 'pi' and the functions {FUNCTIONS}")
    counts = collections.Counter(names)
    repeated = sorted(n for n, k in counts.items() if k > 1)
    if repeated:
        raise ValueError(f"{field}: name(s) {repeated} declared more than once")


def compile_expression(text: str, symbols: dict, field: str = "expression") -> ca.SX:
    """Compile one expression string to a scalar SX.

    Parameters
    ----------
    text : str
        The expression, following the grammar in the module docstring.
    symbols : dict of str to casadi.SX
        Scalar SX that names in ``text`` refer to.
    field : str, optional
        Where ``text`` comes from, used in error messages.

    Returns
    -------
    casadi.SX
        A 1x1 SX; numbers become SX constants.

    Raises
    ------
    ExpressionError
        If ``text`` is not a string or is not accepted by the grammar.
    ValueError
        If a symbol name is invalid (see :func:`check_names`) or a symbol is not scalar.
    """
    return _compile(text, _scalar_symbols(symbols, field), field)


def _scalar_symbols(symbols, field):
    """``symbols`` checked (:func:`check_names`, scalar) and as SX, made once per call of the
    public functions (linear in the number of symbols)."""
    check_names(symbols, field)
    scalars = {name: ca.SX(value) for name, value in symbols.items()}
    not_scalar = [name for name, value in scalars.items() if not value.is_scalar()]
    if not_scalar:
        raise ValueError(f"{field}: symbol(s) {not_scalar} are not scalar")
    return scalars


def _compile(text, scalars, field):
    if not isinstance(text, str):
        raise ExpressionError(f"{field}: expected an expression string, "
                              f"got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{field}: expression is {len(text)} characters long, "
                              f"the limit is {MAX_LENGTH}")
    return _Parser(text, scalars, field).parse()


def compile_expressions(texts, symbols: dict, field: str) -> ca.SX:
    """Compile a list of expression strings to a column SX.

    Parameters
    ----------
    texts : list or tuple of str
        The expressions.
    symbols : dict of str to casadi.SX
        Scalar SX that names in the expressions refer to.
    field : str
        Where the list comes from; errors name ``f"{field}[{i}]"``.

    Returns
    -------
    casadi.SX
        An ``n x 1`` SX, ``n = len(texts)``.

    Raises
    ------
    ExpressionError
        If ``texts`` is not a list or tuple, or one of its expressions is not accepted.
    """
    if not isinstance(texts, (list, tuple)):
        raise ExpressionError(f"{field}: expected a list of expression strings, "
                              f"got {type(texts).__name__}")
    scalars = _scalar_symbols(symbols, field)
    rows = [_compile(text, scalars, f"{field}[{i}]") for i, text in enumerate(texts)]
    return ca.vertcat(ca.SX(0, 1), *rows)


def constant(value, field: str) -> float:
    """Evaluate a number or a constant expression string to a finite float.

    Parameters
    ----------
    value : int, float or str
        A number, or an expression whose only name is ``pi``, e.g. ``"-pi/2"``.
    field : str
        Where ``value`` comes from, used in error messages.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ExpressionError
        If ``value`` has another type (``bool`` included), the string is not accepted,
        or the value is not finite.
    """
    if isinstance(value, str):
        result = float(ca.evalf(compile_expression(value, {}, field)))
    elif isinstance(value, numbers.Real) and not isinstance(value, bool):
        result = float(value)
    else:
        raise ExpressionError(f"{field}: expected a number or a constant expression "
                              f"string, got {type(value).__name__} {value!r}")
    if not math.isfinite(result):
        raise ExpressionError(f"{field}: value {value!r} is not finite ({result})")
    return result
