"""Initial-condition expressions such as ``"-cos(2*pi*x)*sin(2*pi*y)"``, evaluated safely.

Only arithmetic, the coordinates x, y, z, the constants pi and e, and a few NumPy functions
(called with their number of arguments) are allowed; anything else (attributes, imports, other
names, keywords) is rejected when the scene is validated. Numbers are evaluated as NumPy floats,
so 1/0 gives inf (refused later as non-finite) rather than an exception.
"""

from __future__ import annotations

import ast

import numpy as np

FUNCTIONS = {name: getattr(np, name) for name in
             ("sin", "cos", "tan", "exp", "log", "sqrt", "abs", "tanh", "sinh", "cosh", "arctan2")}
ARITY = {name: 2 if name == "arctan2" else 1 for name in FUNCTIONS}
CONSTANTS = {"pi": np.pi, "e": np.e}
VARIABLES = ("x", "y", "z")
_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load, ast.Constant,
          ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.USub, ast.UAdd, ast.Mod)


def check_expression(text: str) -> str | None:
    """An error message if ``text`` is not an allowed expression, else None."""
    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as e:
        return f"not a valid expression ({e.msg}): {text!r}"
    allowed = set(FUNCTIONS) | set(CONSTANTS) | set(VARIABLES)
    called = {id(node.func) for node in ast.walk(tree) if isinstance(node, ast.Call)}
    for node in ast.walk(tree):
        if not isinstance(node, _NODES):
            return f"{type(node).__name__} is not allowed in an expression: {text!r}"
        if isinstance(node, ast.Name):
            if node.id not in allowed:
                return (f"unknown name '{node.id}' in {text!r}; allowed: {', '.join(VARIABLES)}, "
                        f"{', '.join(CONSTANTS)}, {', '.join(FUNCTIONS)}")
            if (node.id in FUNCTIONS) != (id(node) in called):
                what = "a function: call it, e.g. sin(x)" if node.id in FUNCTIONS else "not a function"
                return f"'{node.id}' is {what}, in {text!r}"
        if isinstance(node, ast.Call):
            name = node.func.id if isinstance(node.func, ast.Name) else None
            if name is not None and name not in allowed:
                continue  # reported as an unknown name when the walk reaches it
            if name not in FUNCTIONS:
                return f"only the functions {', '.join(FUNCTIONS)} can be called, in {text!r}"
            if node.keywords or len(node.args) != ARITY[name]:
                return f"{name} takes {ARITY[name]} argument(s) and no keywords, in {text!r}"
        if isinstance(node, ast.Constant) and (isinstance(node.value, bool)
                                               or not isinstance(node.value, (int, float))):
            return f"only numbers are allowed as constants in {text!r}"
    return None


class _FloatConstants(ast.NodeTransformer):
    """Wrap every number in ``_float(...)`` so that arithmetic follows NumPy (1/0 -> inf)."""

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        return ast.Call(func=ast.Name("_float", ast.Load()), args=[node], keywords=[])


def evaluate(text: str | float, x: np.ndarray) -> np.ndarray:
    """Evaluate a number or a checked expression at positions ``x`` of shape (n, d)."""
    n, d = x.shape
    if not isinstance(text, str):
        return np.full(n, float(text))
    message = check_expression(text)
    if message:
        raise ValueError(message)
    names = dict(FUNCTIONS, **CONSTANTS, _float=np.float64)
    for a in range(3):
        names[VARIABLES[a]] = x[:, a] if a < d else np.zeros(n)
    tree = ast.fix_missing_locations(_FloatConstants().visit(ast.parse(text, mode="eval")))
    with np.errstate(all="ignore"):
        value = eval(compile(tree, "<expression>", "eval"), {"__builtins__": {}}, names)
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
