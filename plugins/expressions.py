"""Mathematical expressions from configs and data files: parsed by a fixed grammar, never run as code.

Every parameter that holds a formula (the stability stage's plant equations,
controllers and Lyapunov candidates, the candidate functions of
``narmax.regressors``) goes through :func:`parse`. The grammar is small and
closed::

    expr   := term (("+" | "-") term)*
    term   := unary (("*" | "/") unary)*
    unary  := ("+" | "-") unary | power
    power  := atom (("^" | "**") unary)?          right-associative: -x^2 = -(x^2)
    atom   := NUMBER | NAME | NAME "(" expr ("," expr)* ")" | "(" expr ")"

NAME is a declared symbol, the constant ``pi``, or (only when followed by
``(``) one of :data:`FUNCTIONS`. Nothing else is accepted: no attribute access,
subscripts, keywords, strings, lambdas, comprehensions, or calls of anything
outside the list. The parser is written by hand (a tokenizer and recursive
descent with a depth limit) rather than on top of Python's ``ast`` or sympy's
``parse_expr``: the latter calls ``eval``, and Python's grammar would make the
whitelist the only barrier. Here there is no path from the text to ``eval``,
``exec`` or an import; evaluation walks the parsed tree with numpy (vectorised)
or builds sympy objects node by node.

Errors are :class:`ExpressionError` (a ``ValueError``) with the 1-based column
of the offending character, so a config loader can point inside the string.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Longest accepted expression and deepest nesting: a formula, not a program.
MAX_LENGTH = 10_000
MAX_DEPTH = 100

CONSTANTS: Mapping[str, float] = {"pi": math.pi}


@dataclass(frozen=True)
class Function:
    """A whitelisted function: its arity range, numpy implementation and sympy name."""

    min_args: int
    max_args: int | None
    numpy: Callable[..., Any]
    sympy: str


def _reduce(fn: Callable[[Any, Any], Any]) -> Callable[..., Any]:
    def apply(*args: Any) -> Any:
        out = args[0]
        for a in args[1:]:
            out = fn(out, a)
        return out

    return apply


FUNCTIONS: Mapping[str, Function] = {
    "sin": Function(1, 1, np.sin, "sin"),
    "cos": Function(1, 1, np.cos, "cos"),
    "tan": Function(1, 1, np.tan, "tan"),
    "asin": Function(1, 1, np.arcsin, "asin"),
    "acos": Function(1, 1, np.arccos, "acos"),
    "atan": Function(1, 1, np.arctan, "atan"),
    "atan2": Function(2, 2, np.arctan2, "atan2"),
    "sinh": Function(1, 1, np.sinh, "sinh"),
    "cosh": Function(1, 1, np.cosh, "cosh"),
    "tanh": Function(1, 1, np.tanh, "tanh"),
    "exp": Function(1, 1, np.exp, "exp"),
    "log": Function(1, 1, np.log, "log"),
    "sqrt": Function(1, 1, np.sqrt, "sqrt"),
    "abs": Function(1, 1, np.abs, "Abs"),
    "sign": Function(1, 1, np.sign, "sign"),
    "min": Function(2, None, _reduce(np.minimum), "Min"),
    "max": Function(2, None, _reduce(np.maximum), "Max"),
}


class ExpressionError(ValueError):
    """An expression outside the grammar; ``column`` is the 1-based position of the problem."""

    def __init__(self, message: str, text: str, column: int):
        self.reason = message
        self.text = text
        self.column = column
        super().__init__(f"{message} at column {column} of {_shown(text)}")


def _shown(text: str) -> str:
    return repr(text if len(text) <= 80 else text[:77] + "...")


# --------------------------------------------------------------------------- tokens

_TOKEN = re.compile(
    r"""
    (?P<space>[ \t]+)
  | (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>\*\*|[-+*/^(),])
    """,
    re.VERBOSE,
)


@dataclass(frozen=True)
class _Token:
    kind: str  # number | name | op | end | bad (a character outside the grammar)
    text: str
    column: int  # 1-based


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # reported when the parser reaches it, so the first problem in reading order wins
            tokens.append(_Token("bad", text[pos], pos + 1))
            return tokens
        kind = m.lastgroup or ""
        if kind != "space":
            tokens.append(_Token(kind, m.group(), pos + 1))
        pos = m.end()
    tokens.append(_Token("end", "", len(text) + 1))
    return tokens


# --------------------------------------------------------------------------- tree

# Nodes are tuples: ("num", float, literal), ("name", str), ("neg", node),
# (op, left, right) for op in + - * / ^, ("call", name, (args...)).
Node = tuple


class _Parser:
    def __init__(self, text: str, symbols: frozenset[str] | None, functions: Mapping[str, Function]):
        self.text = text
        self.tokens = _tokenize(text)
        self.i = 0
        self.symbols = symbols
        self.functions = functions
        self.names: set[str] = set()
        self.depth = 0

    # helpers
    def peek(self) -> _Token:
        tok = self.tokens[self.i]
        if tok.kind == "bad":
            raise self.fail(f"unexpected character {tok.text!r}", tok)
        return tok

    def take(self) -> _Token:
        tok = self.peek()
        self.i += 1
        return tok

    def fail(self, message: str, tok: _Token) -> ExpressionError:
        return ExpressionError(message, self.text, tok.column)

    def expect(self, op: str) -> _Token:
        tok = self.take()
        if tok.kind != "op" or tok.text != op:
            found = "the end" if tok.kind == "end" else repr(tok.text)
            raise self.fail(f"expected {op!r}, found {found}", tok)
        return tok

    def nest(self, tok: _Token) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.fail(f"nested deeper than {MAX_DEPTH} levels", tok)

    # grammar
    def parse(self) -> Node:
        if self.peek().kind == "end":
            raise self.fail("empty expression", self.peek())
        node = self.expr()
        tok = self.peek()
        if tok.kind != "end":
            raise self.fail(f"unexpected {tok.text!r}", tok)
        return node

    def expr(self) -> Node:
        node = self.term()
        while self.peek().kind == "op" and self.peek().text in "+-":
            op = self.take().text
            node = (op, node, self.term())
        return node

    def term(self) -> Node:
        node = self.unary()
        while self.peek().kind == "op" and self.peek().text in ("*", "/"):
            op = self.take().text
            node = (op, node, self.unary())
        return node

    def unary(self) -> Node:
        tok = self.peek()
        if tok.kind == "op" and tok.text in "+-":
            self.take()
            self.nest(tok)
            inner = self.unary()
            self.depth -= 1
            return ("neg", inner) if tok.text == "-" else inner
        return self.power()

    def power(self) -> Node:
        base = self.atom()
        tok = self.peek()
        if tok.kind == "op" and tok.text in ("^", "**"):
            self.take()
            self.nest(tok)
            exponent = self.unary()
            self.depth -= 1
            return ("^", base, exponent)
        return base

    def atom(self) -> Node:
        tok = self.take()
        if tok.kind == "number":
            return ("num", float(tok.text), tok.text)
        if tok.kind == "name":
            if self.peek().kind == "op" and self.peek().text == "(":
                return self.call(tok)
            return self.name(tok)
        if tok.kind == "op" and tok.text == "(":
            self.nest(tok)
            node = self.expr()
            self.depth -= 1
            self.expect(")")
            return node
        found = "the end of the expression" if tok.kind == "end" else repr(tok.text)
        raise self.fail(f"expected a number, a name or '(', found {found}", tok)

    def name(self, tok: _Token) -> Node:
        name = tok.text
        if name.startswith("__"):
            raise self.fail(f"name {name!r} is not allowed", tok)
        if name in self.functions:
            raise self.fail(f"function {name!r} needs arguments in parentheses", tok)
        if name in CONSTANTS and (self.symbols is None or name not in self.symbols):
            return ("num", CONSTANTS[name], name)
        if self.symbols is not None and name not in self.symbols:
            known = ", ".join(sorted(self.symbols)) or "none"
            raise self.fail(f"unknown name {name!r} (declared: {known})", tok)
        self.names.add(name)
        return ("name", name)

    def call(self, tok: _Token) -> Node:
        fn = self.functions.get(tok.text)
        if fn is None:
            allowed = ", ".join(sorted(self.functions))
            raise self.fail(f"{tok.text!r} is not an allowed function (allowed: {allowed})", tok)
        self.expect("(")
        self.nest(tok)
        args = [self.expr()]
        while self.peek().kind == "op" and self.peek().text == ",":
            self.take()
            args.append(self.expr())
        self.depth -= 1
        self.expect(")")
        if len(args) < fn.min_args or (fn.max_args is not None and len(args) > fn.max_args):
            want = str(fn.min_args) if fn.min_args == fn.max_args else f"at least {fn.min_args}"
            raise self.fail(f"{tok.text}() takes {want} argument(s), got {len(args)}", tok)
        return ("call", tok.text, tuple(args))


# --------------------------------------------------------------------------- API


@dataclass(frozen=True)
class Expr:
    """A parsed expression: its text, the names it uses, and evaluators (numpy, sympy)."""

    text: str
    tree: Node
    names: frozenset[str]
    functions: Mapping[str, Function]

    def evaluate(self, env: Mapping[str, Any]) -> Any:
        """Evaluate with numpy, element-wise over arrays in ``env`` (name -> array or number).

        Division by zero and the like give inf or NaN, as numpy does; callers
        decide what a non-finite value means for their data.
        """
        missing = sorted(self.names - set(env))
        if missing:
            raise KeyError(f"{self.text!r} needs {', '.join(missing)}")
        with np.errstate(all="ignore"):
            return _evaluate(self.tree, env, self.functions)

    def to_sympy(self, symbols: Mapping[str, Any] | None = None, *, rational: bool = False) -> Any:
        """The expression as sympy objects; names become ``symbols[name]`` (default: plain Symbols).

        Decimal literals become Floats, or exact Rationals with ``rational=True``.
        """
        import sympy as sp

        table = dict(symbols or {})
        for n in self.names:
            table.setdefault(n, sp.Symbol(n))
        return _to_sympy(self.tree, table, rational, sp, self.functions)

    def __str__(self) -> str:
        return self.text


def parse(
    text: str,
    symbols: Iterable[str] | None = None,
    *,
    functions: Mapping[str, Function] = FUNCTIONS,
) -> Expr:
    """Parse ``text`` by the grammar of this module.

    Parameters
    ----------
    text:
        The formula, e.g. ``"v*sin(alpha)/d"``.
    symbols:
        The names it may use (None: any name that is not a function).
    functions:
        The callable names (default :data:`FUNCTIONS`).

    Raises
    ------
    ExpressionError
        Anything outside the grammar, an undeclared name, a wrong arity, with
        the 1-based column.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expected a string, got {type(text).__name__}", repr(text), 1)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"longer than {MAX_LENGTH} characters", text, MAX_LENGTH + 1)
    declared = None if symbols is None else frozenset(symbols)
    parser = _Parser(text, declared, functions)
    try:
        tree = parser.parse()
    except RecursionError:  # only reachable with a tiny interpreter stack; MAX_DEPTH guards the default
        raise ExpressionError("nested too deeply", text, 1) from None
    return Expr(text=text, tree=tree, names=frozenset(parser.names), functions=functions)


# numpy's ufuncs, not Python's operators: 1/0 on floats is inf (as on arrays), not ZeroDivisionError.
_NUMPY_OPS: Mapping[str, Callable[[Any, Any], Any]] = {
    "+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide, "^": np.power,
}
_SYMPY_OPS: Mapping[str, Callable[[Any, Any], Any]] = {
    "+": operator.add, "-": operator.sub, "*": operator.mul, "/": operator.truediv, "^": operator.pow,
}


def _evaluate(node: Node, env: Mapping[str, Any], functions: Mapping[str, Function]) -> Any:
    kind = node[0]
    if kind == "num":
        return node[1]
    if kind == "name":
        value = env[node[1]]
        return np.asarray(value, dtype=float) if not isinstance(value, float | int) else float(value)
    if kind == "neg":
        return -_evaluate(node[1], env, functions)
    if kind == "call":
        args = [_evaluate(a, env, functions) for a in node[2]]
        return functions[node[1]].numpy(*args)
    return _NUMPY_OPS[kind](_evaluate(node[1], env, functions), _evaluate(node[2], env, functions))


def _to_sympy(node: Node, table: Mapping[str, Any], rational: bool, sp: Any, functions: Mapping[str, Function]) -> Any:
    kind = node[0]
    if kind == "num":
        literal = node[2]
        if literal in CONSTANTS:
            return sp.pi if literal == "pi" else sp.Float(node[1])
        if re.fullmatch(r"\d+", literal):
            return sp.Integer(int(literal))
        return sp.Rational(literal) if rational else sp.Float(literal)
    if kind == "name":
        return table[node[1]]
    if kind == "neg":
        return -_to_sympy(node[1], table, rational, sp, functions)
    if kind == "call":
        fn = getattr(sp, functions[node[1]].sympy)
        return fn(*[_to_sympy(a, table, rational, sp, functions) for a in node[2]])
    return _SYMPY_OPS[kind](_to_sympy(node[1], table, rational, sp, functions),
                            _to_sympy(node[2], table, rational, sp, functions))


__all__ = ["CONSTANTS", "FUNCTIONS", "Expr", "ExpressionError", "Function", "parse"]
