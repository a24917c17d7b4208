"""Safe evaluation of the math expressions in configuration files (``xi0 = "2*sin(2*pi*x)"``).

An expression is parsed with :func:`ast.parse` and compiled, node by node, into a tree of small
Python closures over numpy functions.  Nothing of the user's text is ever passed to ``eval``,
``exec`` or ``compile``; every syntax-tree node is checked against the grammar below and anything
else is refused at compile time with a :class:`~thermobeam.errors.ParameterError` that names
the construct.

Grammar accepted (everything else is refused):

- numbers: ``int`` and ``float`` literals (``2``, ``0.5``, ``1e-3``), finite in float64; not
  ``True``/``False``, ``None``, ``...``, complex (``1j``), strings or bytes, nor a number
  followed at once by a name (``1if``, which Python deprecates) or a backslash;
- names: the variables (``x`` by default, ``x, y`` for two-variable fields) and the constants
  of :data:`ALLOWED_CONSTANTS` (``pi``, ``e``);
- calls ``f(a, b, ...)`` of a function of :data:`ALLOWED_FUNCTIONS` by its bare name, with
  exactly its number of positional arguments (no ``*args``, no keywords);
- unary ``+ -`` and ``not``; binary ``+ - * / // % **``;
- comparisons ``< <= > >= == !=``, chained as in Python (``0 < x < 1``);
- ``and``, ``or`` and the conditional ``a if cond else b``, all elementwise.

Truth values are elementwise: a value is true where it is nonzero, and comparisons, ``not``,
``and`` and ``or`` give 1.0 / 0.0 (so ``(x < 0.5)*2`` is a step).  The conditional and
``where(cond, a, b)`` evaluate each arm only at the points that select it, and ``and``/``or``
evaluate their right operand only where the left does not decide the result (elementwise
short-circuit), so ``log(x) if x > 0 else 0`` is fine at ``x = 0``.  All operands of a
comparison chain are evaluated everywhere.

All arithmetic is float64 (literals become ``np.float64``), so ``9**9**9`` overflows instead of
computing a huge Python integer.  Overflow, division by zero and invalid operations (``log`` or
``sqrt`` of a negative number) raise ParameterError when the expression is evaluated, as does
a non-finite result.  Limits: at most :data:`MAX_LENGTH` characters, :data:`MAX_NODES`
syntax-tree nodes and a nesting depth of :data:`MAX_DEPTH`.
"""

from __future__ import annotations

import ast
import re
import tokenize
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from thermobeam.errors import ParameterError, excerpt

#: Longest accepted expression text, in characters (the parser runs only on shorter text).
MAX_LENGTH = 1000
#: Most syntax-tree nodes (operators and name contexts included) of an accepted expression.
MAX_NODES = 500
#: Deepest nesting of syntax-tree nodes; keeps compilation and evaluation far from the
#: interpreter's recursion limit.
MAX_DEPTH = 64

#: Named constants usable in expressions.
ALLOWED_CONSTANTS: Mapping[str, float] = MappingProxyType({"pi": np.pi, "e": np.e})


class Function(NamedTuple):
    """A function usable in expressions: its numpy implementation and its number of arguments."""

    implementation: Callable[..., np.ndarray]
    arity: int


_UNARY = ("sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh", "arcsinh",
          "arccosh", "arctanh", "exp", "expm1", "log", "log1p", "log10", "log2", "sqrt", "cbrt",
          "abs", "sign", "floor", "ceil")
_BINARY = ("arctan2", "hypot", "minimum", "maximum", "heaviside")

#: Functions usable in expressions, by name.  All are the numpy functions of the same name
#: (``abs`` is ``np.abs``); ``clip(a, lo, hi)`` is ``np.clip``, and ``where(cond, a, b)``
#: behaves as the conditional ``a if cond else b`` (each arm evaluated only where selected).
ALLOWED_FUNCTIONS: Mapping[str, Function] = MappingProxyType(
    {name: Function(getattr(np, name), 1) for name in _UNARY}
    | {name: Function(getattr(np, name), 2) for name in _BINARY}
    | {"clip": Function(np.clip, 3), "where": Function(np.where, 3)}
)

# A compiled node: maps the variables' values (equal-shape arrays) to a float64 array or scalar.
_Evaluator = Callable[[tuple[np.ndarray, ...]], np.ndarray]

_BINARY_OPERATORS = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
                     ast.Div: np.true_divide, ast.FloorDiv: np.floor_divide, ast.Mod: np.remainder,
                     ast.Pow: np.power}
_COMPARISONS = {ast.Lt: np.less, ast.LtE: np.less_equal, ast.Gt: np.greater,
                ast.GtE: np.greater_equal, ast.Eq: np.equal, ast.NotEq: np.not_equal}
_UNARY_OPERATORS = {ast.UAdd: np.positive, ast.USub: np.negative}

# How refused constructs are named in error messages.
_OPERATOR_SPELLING = {ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>", ast.BitOr: "|",
                      ast.BitXor: "^", ast.BitAnd: "&", ast.Invert: "~", ast.Is: "is",
                      ast.IsNot: "is not", ast.In: "in", ast.NotIn: "not in"}
_CONSTRUCT_NAMES = {
    ast.Attribute: "attribute access", ast.Subscript: "a subscript",
    ast.Lambda: "a lambda", ast.ListComp: "a list comprehension",
    ast.SetComp: "a set comprehension", ast.DictComp: "a dict comprehension",
    ast.GeneratorExp: "a generator expression", ast.JoinedStr: "an f-string",
    ast.FormattedValue: "an f-string field", ast.NamedExpr: "an assignment expression (:=)",
    ast.Starred: "a starred argument (*)", ast.Dict: "a dict display",
    ast.Set: "a set display", ast.List: "a list display", ast.Tuple: "a tuple",
    ast.Await: "await", ast.Yield: "yield", ast.YieldFrom: "yield from",
}
#: Names and numeric literals as the tokenizer reads them, left to right: a name whole (its
#: digits start no number), a number whole (Python's grammar, no backtracking into a shorter
#: one) and, as ``name``, a name that follows it at once, as in ``1if`` or ``0x1for``.
_NAME_OR_NUMBER = re.compile(r"(?>[^\W\d]\w*)|(?>" + tokenize.Number
                             + r")(?P<name>[^\W\d]\w*)?")
#: A string literal without escapes (any backslash is refused before) or a comment: a '#'
#: outside strings, to the end of its line.
_STRING_OR_COMMENT = re.compile(r"'[^'\n]*'|\"[^\"\n]*\"|#[^\n]*")
_LITERAL_NAMES = {bool: "a boolean literal", str: "a string literal", bytes: "a bytes literal",
                  complex: "a complex literal", type(None): "None", type(...): "the literal ..."}


@dataclass(frozen=True)
class Expression:
    """A compiled expression: call it as ``expr(x)`` (or ``expr(x, y)`` for the variables
    ``("x", "y")``) with numbers or arrays; the result is a new float64 array of their broadcast
    shape.  Constructing one compiles ``source`` (see :func:`compile_expression`).

    Equality and hash go by ``(source, variables)``, so caches may key on an Expression; the
    ``key`` (the parameter named in errors) does not take part.  Pickling ships only the text
    and recompiles it, so Expressions travel to worker processes.
    """

    source: str
    key: str = field(compare=False)
    variables: tuple[str, ...] = ("x",)
    _evaluate: _Evaluator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        _check_variables(self.variables)
        object.__setattr__(self, "_evaluate", _Compiler(self).compile_text())

    def __reduce__(self):
        # The closure tree cannot be pickled; the text recompiles to the same tree.
        return (Expression, (self.source, self.key, self.variables))

    def __call__(self, *values: ArrayLike) -> np.ndarray:
        """The expression at the given values of the variables (in the order of ``variables``).

        Raises ParameterError naming ``key`` when the expression overflows, divides by zero,
        is undefined (e.g. ``log`` of a negative number) or is not finite at these values.
        """
        if len(values) != len(self.variables):
            raise TypeError(f"expression in {', '.join(self.variables)} takes {len(self.variables)}"
                            f" argument(s), got {len(values)}")
        # Equal shapes let the conditional restrict every variable with one boolean mask.
        env = tuple(np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in values)))
        shape = env[0].shape if env else ()
        at = (f"for the given {', '.join(self.variables)}" if self.variables
              else "as a constant")
        try:
            # Underflow to zero is the right answer (exp(-1000)); the others are errors.
            with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
                result = self._evaluate(env)
        except (FloatingPointError, OverflowError, ZeroDivisionError) as exc:
            kind = ("overflows" if "overflow" in str(exc)
                    else "divides by zero" if "divide by zero" in str(exc) else "is undefined")
            raise ParameterError(self.key, f"{kind} {at} (numpy: {exc})", self.source) from None
        out = np.array(np.broadcast_to(result, shape), dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise ParameterError(self.key, f"is not finite {at}", self.source)
        return out


def compile_expression(text: str, key: str, variables: tuple[str, ...] = ("x",)) -> Expression:
    """Compile ``text`` (see the module docstring for the grammar) into an :class:`Expression`
    in ``variables``.

    Raises ParameterError(key, ...) if ``text`` is not a string, is too long, too deeply nested,
    not valid syntax, or uses anything outside the grammar.  ``variables`` is the caller's
    choice, not the user's: invalid names there raise ValueError.
    """
    return Expression(text, key, variables)


def _check_variables(variables: tuple[str, ...]) -> None:
    for name in variables:
        if (not isinstance(name, str) or not name.isidentifier() or name.startswith("__")
                or name in ALLOWED_CONSTANTS or name in ALLOWED_FUNCTIONS):
            raise ValueError(f"invalid expression variable {name!r}")
    if len(set(variables)) != len(variables):
        raise ValueError(f"repeated expression variables {variables!r}")


def _constant(value: float) -> _Evaluator:
    number = np.float64(value)
    return lambda env: number


def _as_float(flags: np.ndarray) -> np.ndarray:
    return flags.astype(np.float64)


def _truth(fn: _Evaluator) -> _Evaluator:
    return lambda env: _as_float(fn(env) != 0)


def _select(mask: np.ndarray, then: _Evaluator, orelse: _Evaluator,
            env: tuple[np.ndarray, ...]) -> np.ndarray:
    """``then`` where ``mask`` is true, ``orelse`` elsewhere, each evaluated only at its own
    points (so an arm that is undefined where it is not selected raises nothing)."""
    mask = np.asarray(mask)
    if mask.all():
        return then(env)
    if not mask.any():
        return orelse(env)
    # A mixed mask depends on the variables, so it has their (common) shape.
    out = np.empty(mask.shape)
    out[mask] = then(tuple(v[mask] for v in env))
    out[~mask] = orelse(tuple(v[~mask] for v in env))
    return out


_ZERO = _constant(0.0)
_ONE = _constant(1.0)


class _Compiler:
    """Turns the syntax tree of one expression into closures, refusing what is not allowed."""

    def __init__(self, expression: Expression):
        self.key = expression.key
        self.text = expression.source
        self.variables = expression.variables

    def refuse(self, detail: str, node: ast.AST | None = None) -> ParameterError:
        if node is not None:
            # Point at the offending part, unless it is the whole text (shown anyway).
            segment = ast.get_source_segment(self.text, node)
            if segment and segment != self.text:
                detail += f": {excerpt(segment, 40)}"
        allowed = ", ".join(self.variables) or "no variables"
        return ParameterError(self.key, f"is not an allowed expression in {allowed}: {detail}",
                              self.text)

    def compile_text(self) -> _Evaluator:
        if not isinstance(self.text, str):
            raise ParameterError(self.key, "must be an expression string", self.text)
        if len(self.text) > MAX_LENGTH:
            raise self.refuse(f"longer than {MAX_LENGTH} characters ({len(self.text)})")
        # Leading whitespace is harmless but an IndentationError for the parser.
        self.text = self.text.strip()
        # What the parser would warn about is refused first, so that no warning filter (a
        # process-wide state, which a thread of its own cannot change safely) is needed for
        # one behaviour under any filter: escapes in string literals ('\d'), and a number
        # followed at once by a name (1if: the parser's "invalid decimal literal").
        if "\\" in self.text:
            raise self.refuse("a backslash (an escape or a line continuation) is not allowed")
        # The scan reads the text without its comments; strings (which the grammar refuses)
        # are read too, as the parser reads an f-string's fields.
        code = _STRING_OR_COMMENT.sub(lambda m: "" if m[0].startswith("#") else m[0], self.text)
        for m in _NAME_OR_NUMBER.finditer(code):
            if m.group("name") is not None:
                raise self.refuse(f"a number followed at once by a name ({m.group(0)!r}): "
                                  "put a space or an operator between them")
        try:
            tree = ast.parse(self.text, mode="eval")
        except SyntaxError as exc:
            reason = "" if exc.msg == "invalid syntax" else f" ({exc.msg})"
            raise self.refuse(f"invalid syntax{reason}") from None
        except (RecursionError, MemoryError, SystemError, ValueError) as exc:
            # Parser limits (nesting, memory) and odd input (e.g. lone surrogates); the class
            # of the parser's error is named, so that an unexpected one can be told apart.
            raise self.refuse(f"the parser cannot read it ({type(exc).__name__}; too deeply "
                              "nested?)") from None
        self.check_size(tree.body)
        return self.compile(tree.body)

    def check_size(self, root: ast.AST) -> None:
        # Iterative, so that the size check itself cannot exhaust the recursion limit.
        stack, count = [(root, 1)], 0
        while stack:
            node, depth = stack.pop()
            count += 1
            if depth > MAX_DEPTH:
                raise self.refuse(f"nested deeper than {MAX_DEPTH} levels")
            if count > MAX_NODES:
                raise self.refuse(f"more than {MAX_NODES} syntax-tree nodes")
            stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))

    def compile(self, node: ast.AST) -> _Evaluator:
        method = getattr(self, f"visit_{type(node).__name__}", None)
        if method is None:
            what = _CONSTRUCT_NAMES.get(type(node), f"the construct {type(node).__name__}")
            raise self.refuse(f"{what} is not allowed", node)
        return method(node)

    def operator(self, table: dict, op: ast.AST, node: ast.AST):
        if type(op) not in table:
            raise self.refuse(f"the operator '{_OPERATOR_SPELLING[type(op)]}' is not allowed", node)
        return table[type(op)]

    def visit_Constant(self, node: ast.Constant) -> _Evaluator:
        value = node.value
        if type(value) not in (int, float):
            raise self.refuse(f"{_LITERAL_NAMES[type(value)]} is not allowed", node)
        try:
            number = np.float64(value)
        except OverflowError:
            number = np.float64(np.inf)
        if not np.isfinite(number):
            raise self.refuse("the number is too large for float64", node)
        return _constant(number)

    def visit_Name(self, node: ast.Name) -> _Evaluator:
        name = node.id
        if name in self.variables:
            index = self.variables.index(name)
            return lambda env: env[index]
        if name in ALLOWED_CONSTANTS:
            return _constant(ALLOWED_CONSTANTS[name])
        if name in ALLOWED_FUNCTIONS:
            raise self.refuse(f"the function '{name}' must be called", node)
        allowed = ", ".join((*self.variables, *ALLOWED_CONSTANTS))
        raise self.refuse(f"unknown name '{name}' (allowed names: {allowed})", node)

    def visit_UnaryOp(self, node: ast.UnaryOp) -> _Evaluator:
        operand = self.compile(node.operand)
        if isinstance(node.op, ast.Not):
            return lambda env: _as_float(operand(env) == 0)
        ufunc = self.operator(_UNARY_OPERATORS, node.op, node)
        return lambda env: ufunc(operand(env))

    def visit_BinOp(self, node: ast.BinOp) -> _Evaluator:
        ufunc = self.operator(_BINARY_OPERATORS, node.op, node)
        left, right = self.compile(node.left), self.compile(node.right)
        return lambda env: ufunc(left(env), right(env))

    def visit_Compare(self, node: ast.Compare) -> _Evaluator:
        ufuncs = [self.operator(_COMPARISONS, op, node) for op in node.ops]
        operands = [self.compile(n) for n in (node.left, *node.comparators)]

        def evaluate(env):
            values = [operand(env) for operand in operands]
            result = ufuncs[0](values[0], values[1])
            for ufunc, a, b in zip(ufuncs[1:], values[1:], values[2:], strict=False):
                result = np.logical_and(result, ufunc(a, b))
            return _as_float(result)

        return evaluate

    def visit_BoolOp(self, node: ast.BoolOp) -> _Evaluator:
        first, *rest = [_truth(self.compile(value)) for value in node.values]
        is_and = isinstance(node.op, ast.And)

        def evaluate(env):
            # A loop, not nested closures, so a long chain costs no recursion depth.
            result = first(env)
            for operand in rest:
                if is_and:
                    result = _select(result != 0, operand, _ZERO, env)
                else:
                    result = _select(result != 0, _ONE, operand, env)
            return result

        return evaluate

    def visit_IfExp(self, node: ast.IfExp) -> _Evaluator:
        return self.conditional(*(self.compile(n) for n in (node.test, node.body, node.orelse)))

    def conditional(self, test: _Evaluator, body: _Evaluator, orelse: _Evaluator) -> _Evaluator:
        return lambda env: _select(test(env) != 0, body, orelse, env)

    def visit_Call(self, node: ast.Call) -> _Evaluator:
        if not isinstance(node.func, ast.Name):
            what = _CONSTRUCT_NAMES.get(type(node.func), "the result of an expression")
            raise self.refuse(f"only named functions may be called, not {what}", node)
        name = node.func.id
        if name not in ALLOWED_FUNCTIONS:
            raise self.refuse(f"unknown function '{name}' (allowed: "
                              f"{', '.join(sorted(ALLOWED_FUNCTIONS))})", node)
        if node.keywords:
            raise self.refuse(f"a keyword argument in the call of '{name}' is not allowed", node)
        if any(isinstance(arg, ast.Starred) for arg in node.args):
            raise self.refuse(f"a starred argument in the call of '{name}' is not allowed", node)
        function = ALLOWED_FUNCTIONS[name]
        if len(node.args) != function.arity:
            raise self.refuse(f"the function '{name}' takes {function.arity} argument(s), "
                              f"got {len(node.args)}", node)
        args = [self.compile(arg) for arg in node.args]
        if name == "where":
            return self.conditional(*args)
        implementation = function.implementation
        return lambda env: implementation(*(arg(env) for arg in args))
