"""Safe arithmetic expressions of named variables (for user-defined plants).

Allowed: numbers, the named variables and constants, ``+ - * / ** %``, unary ``+ -``, and
calls of a fixed list of numpy functions.  Anything else (attributes, subscripts, lambdas,
comprehensions, keywords, strings, unknown names) is rejected with a message that names it.
The checked syntax tree is compiled with no builtins, so evaluation cannot reach Python.

Bounded cost: an expression has at most ``MAX_LENGTH`` characters; integer literals become
floats (Python's exact integer power makes ``9**9**9`` run for ever), and every constant
sub-expression is evaluated once when the expression is compiled, so one that overflows or
divides by zero is an error there, not a hang or a NaN in the run.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

__all__ = ["ExpressionError", "FUNCTIONS", "compile_expression", "ExpressionPlant"]

F = NDArray[np.float64]

FUNCTIONS: dict[str, Callable[..., object]] = {
    name: getattr(np, name) for name in (
        "sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "sinh", "cosh", "tanh",
        "exp", "log", "log10", "sqrt", "abs", "sign", "minimum", "maximum", "hypot", "sinc")}
CONSTANTS = {"pi": float(np.pi), "e": float(np.e)}
_BINOPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod)
_UNARY = (ast.UAdd, ast.USub)
MAX_LENGTH = 1000


class ExpressionError(ValueError):
    pass


def _check(node: ast.AST, names: set[str], text: str) -> None:
    if isinstance(node, ast.Expression):
        _check(node.body, names, text)
    elif isinstance(node, ast.BinOp) and isinstance(node.op, _BINOPS):
        _check(node.left, names, text)
        _check(node.right, names, text)
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, _UNARY):
        _check(node.operand, names, text)
    elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
            and not isinstance(node.value, bool):
        pass
    elif isinstance(node, ast.Name):
        if node.id not in names and node.id not in CONSTANTS and node.id not in FUNCTIONS:
            raise ExpressionError(f"'{text}': unknown name '{node.id}' (known: "
                                  f"{', '.join(sorted(names | set(CONSTANTS)))})")
        if node.id in FUNCTIONS:
            raise ExpressionError(f"'{text}': '{node.id}' is a function, call it")
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            raise ExpressionError(f"'{text}': calling '{what}' is not allowed (allowed: "
                                  f"{', '.join(sorted(FUNCTIONS))})")
        if node.keywords:
            raise ExpressionError(f"'{text}': keyword arguments are not allowed")
        for a in node.args:
            _check(a, names, text)
    else:
        raise ExpressionError(f"'{text}': '{type(node).__name__}' is not allowed (only "
                              "arithmetic, numbers, names and numpy functions)")


class _Fold(ast.NodeTransformer):
    """Integer literals to floats; constant sub-expressions evaluated (in floats) and
    replaced by their value; one that is not a finite number is an ``ExpressionError``."""

    def __init__(self, text: str, env: dict[str, object]):
        self.text = text
        self.env = env

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        if isinstance(node.value, int) and not isinstance(node.value, bool):
            try:
                return ast.copy_location(ast.Constant(float(node.value)), node)
            except OverflowError:
                raise ExpressionError(f"'{self.text}': the number {node.value} is too "
                                      "large") from None
        return node

    def generic_visit(self, node: ast.AST) -> ast.AST:
        node = super().generic_visit(node)
        if isinstance(node, (ast.BinOp, ast.UnaryOp, ast.Call)) and _constant(node):
            expr = ast.fix_missing_locations(ast.Expression(body=node))
            part = ast.get_source_segment(self.text.strip(), node) or ast.unparse(node)
            try:
                with np.errstate(all="raise"):
                    value = float(eval(compile(expr, "<constant>", "eval"),  # noqa: S307
                                       dict(self.env)))
            except (ArithmeticError, FloatingPointError, ValueError):
                value = float("nan")
            if not np.isfinite(value):
                raise ExpressionError(f"'{self.text}': the constant part '{part}' is not a "
                                      "finite number (it overflows or divides by zero)")
            return ast.copy_location(ast.Constant(value), node)
        return node


def _constant(node: ast.AST) -> bool:
    """Only literals and the named constants (pi, e) below ``node``."""
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and n.id not in CONSTANTS and not (
                n.id in FUNCTIONS and isinstance(node, ast.Call)):
            return False
    return True


def compile_expression(text: str, names: set[str]) -> Callable[[Mapping[str, float]], float]:
    """Check and compile ``text``; the result evaluates it on a mapping of names."""
    if not isinstance(text, str):
        text = repr(text)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"'{text[:40]}...': {len(text)} characters; an expression may "
                              f"have at most {MAX_LENGTH}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"'{text}': not an expression "
                              f"({getattr(exc, 'msg', 'nested too deeply')})") from None
    _check(tree, set(names), text)
    env = {"__builtins__": {}, **FUNCTIONS, **CONSTANTS}
    tree = ast.fix_missing_locations(_Fold(text, env).visit(tree))
    code = compile(tree, "<expression>", "eval")

    def evaluate(values: Mapping[str, float]) -> float:
        return float(eval(code, env, dict(values)))  # noqa: S307 - checked tree, no builtins

    return evaluate


@dataclass(frozen=True)
class ExpressionPlant:
    """A plant given as expressions: drift ``f``, input matrix ``B`` and the SDC ``A``."""

    state_names: list[str]
    input_names: list[str]
    constants: dict[str, float]
    f_exprs: list[Callable[[Mapping[str, float]], float]]
    b_exprs: list[list[Callable[[Mapping[str, float]], float]]]
    a_exprs: list[list[Callable[[Mapping[str, float]], float]]]
    trim_u: F | None = None
    aero_constants: tuple[str, ...] = ()
    aero: float = 1.0

    def _vals(self, x: F) -> dict[str, float]:
        c = dict(self.constants)
        for k in self.aero_constants:
            c[k] *= self.aero
        c.update(zip(self.state_names, (float(v) for v in x), strict=True))
        return c

    def f(self, x: F) -> F:
        v = self._vals(x)
        return np.array([e(v) for e in self.f_exprs])

    def b(self, x: F) -> F:
        v = self._vals(x)
        return np.array([[e(v) for e in row] for row in self.b_exprs])

    def sdc(self, x: F) -> tuple[F, F]:
        v = self._vals(x)
        return np.array([[e(v) for e in row] for row in self.a_exprs]), self.b(x)

    def trim(self, alpha: float, x: F) -> tuple[F, F]:
        """Regulation to the origin (expression plants give no trim law)."""
        return np.zeros(len(self.state_names)), np.zeros(len(self.input_names))

    def scaled(self, aero: float) -> ExpressionPlant:
        return replace(self, aero=self.aero * aero)

    @staticmethod
    def build(states: list[str], inputs: list[str], constants: dict[str, float],
              f: list[str], b: list[list[str]], a: list[list[str]],
              aero_constants: list[str]) -> ExpressionPlant:
        names = set(states) | set(constants)
        n, m = len(states), len(inputs)
        if len(f) != n or len(a) != n or any(len(r) != n for r in a) or len(b) != n or \
                any(len(r) != m for r in b):
            raise ExpressionError(f"shapes: f needs {n} entries, A {n}x{n}, B {n}x{m}")
        unknown = [k for k in aero_constants if k not in constants]
        if unknown:
            raise ExpressionError(f"aero_constants {unknown} are not among the constants")
        return ExpressionPlant(list(states), list(inputs), dict(constants),
                               [compile_expression(t, names) for t in f],
                               [[compile_expression(t, names) for t in row] for row in b],
                               [[compile_expression(t, names) for t in row] for row in a],
                               aero_constants=tuple(aero_constants))
