"""Fuzzing the expression parser with generated Python: nothing outside the grammar is accepted, nothing runs.

Snippets are built from a recursive strategy over Python's constructs, each
marked in or out of the grammar of :mod:`plugins.expressions`: attribute
access, subscripts, dunders, lambdas, calls of names off the whitelist,
strings and f-strings, comprehensions, the walrus, conditionals, boolean and
comparison operators, literals of lists, dicts, sets and tuples, keyword
arguments, statements. Some leaves are live payloads (they create a file or
set a global when Python runs them; a control test runs them in a
subprocess to prove it). A snippet out of the grammar must raise
``ExpressionError``; one in it must parse, evaluate with numpy and convert
to sympy, and the two evaluations agree.
"""

from __future__ import annotations

import builtins
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from plugins.expressions import MAX_EXPONENT, ExpressionError, parse
from tests.robustness.helpers import fuzz_settings

SYMBOLS = ("x", "y", "z")
ENV = {"x": 0.7, "y": -1.3, "z": 2.1}
MARK = "fuzz_payload_ran"
PAYLOADS = (  # each creates ./MARK or sets builtins.PWNED when Python evaluates it
    f"__import__('pathlib').Path('{MARK}').touch()",
    f"open('{MARK}', 'w')",
    "exec('import builtins; builtins.PWNED = 1')",
    "setattr(__import__('builtins'), 'PWNED', 1)",
)
ESCAPES = ("().__class__.__base__.__subclasses__()", "sin.__globals__['__builtins__']", "x.__init__.__globals__")
# a few fixed snippets that people try, with the grammar's verdict False
FIXED = ("ｅｘｅｃ('1')", "x \\\n + 1", "x # comment", "x; y", "import os", "...", "None", "True",
         "yield x", "await x", "x,", "()", "sin()", "sin(1,)", "1 +", "x y", "1.2.3", "0x1f", "1_000", "1j",
         "٣ + x", "x²", "\x00", "$x", "`x`", "sin(x=1)", "max(*x)", "x @ y", "x % y", "x // y", "~x", "x << 1")

Snippet = tuple[str, bool]  # (text, inside the grammar)


def _wrap(fmt: str, ok: bool):
    return lambda parts: (fmt.format(*(p[0] for p in parts)), ok and all(p[1] for p in parts))


_leaves = st.one_of(
    st.sampled_from(SYMBOLS).map(lambda s: (s, True)),
    st.sampled_from(("1", "2.5", "0.25", ".5", "3e-2", "pi")).map(lambda s: (s, True)),
    st.sampled_from(("w", "os", "sys", "__builtins__", "__class__", "_x", "True", "None", "lambda_")).map(
        lambda s: (s, False)),
    st.sampled_from(PAYLOADS + ESCAPES).map(lambda s: (s, False)),
    st.sampled_from(("'s'", '"s"', "b'x'", "f'{x}'", "r'x'")).map(lambda s: (s, False)),
)


def _grow(children: st.SearchStrategy[Snippet]) -> st.SearchStrategy[Snippet]:
    one, two = st.tuples(children), st.tuples(children, children)
    allowed = [one.map(_wrap(f, True)) for f in ("-{}", "({})", "sin({})", "exp({})", "abs({})")]
    allowed += [two.map(_wrap(f, True)) for f in ("{} + {}", "{} - {}", "{} * {}", "{} / {}", "{}^2",
                                                   "({})**({})", "max({}, {})", "atan2({}, {})")]
    banned = [one.map(_wrap(f, False)) for f in (
        "{}.real", "{}.__class__", "{}[0]", "{}[1:2]", "lambda: {}", "lambda q: {}", "[{} for q in x]",
        "(q := {})", "not {}", "eval({})", "getattr({}, 'x')", "print({})", "sin(q={})", "{{{}}}", "[{}]",
        "({},)", "f'{{{}}}'", "{}()", "(lambda: 0)({})", "globals()[{}]", "sin.__call__({})", "*{}")]
    banned += [two.map(_wrap(f, False)) for f in (
        "{} if x else {}", "{} and {}", "{} or {}", "{} == {}", "{} < {}", "{} % {}", "{} // {}",
        "{} | {}", "{} & {}", "{} << {}", "{{{}: {}}}", "{}, {}", "{}; {}", "{} @ {}", "sin({}, {})")]
    return st.one_of(*allowed, *banned)


snippets = st.recursive(_leaves, _grow, max_leaves=8)


def _sympy_value(expr) -> float:
    import sympy as sp

    value = expr.to_sympy({s: sp.Symbol(s) for s in SYMBOLS}).subs({sp.Symbol(k): v for k, v in ENV.items()})
    return complex(sp.N(value)).real if value.is_finite else math.nan


@given(snippets)
@fuzz_settings(400)
def test_nothing_outside_the_grammar_is_accepted_and_nothing_runs(snippet):
    text, inside = snippet
    try:
        expr = parse(text, SYMBOLS)
    except ExpressionError as exc:
        assert not inside or any(w in str(exc) for w in ("exponent", "overflows", "when expanded")), (text, exc)
        return
    finally:
        assert not hasattr(builtins, "PWNED")
    assert inside, f"accepted outside the grammar: {text!r}"
    assert expr.names <= set(SYMBOLS)
    with np.errstate(all="ignore"):
        value = float(expr.evaluate(ENV))
    if math.isfinite(value) and abs(value) < 1e12:
        assert _sympy_value(expr) == pytest.approx(value, rel=1e-9, abs=1e-9), text


@pytest.mark.parametrize("text", FIXED)
def test_fixed_snippets_are_rejected(text):
    with pytest.raises(ExpressionError):
        parse(text, SYMBOLS)


def test_the_payloads_are_live_and_the_parser_does_not_run_them(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for payload in PAYLOADS + ESCAPES:
        with pytest.raises(ExpressionError):
            parse(payload, SYMBOLS)
        with pytest.raises(ExpressionError):
            parse(payload)  # any name allowed: still no calls, attributes or strings
    assert not (tmp_path / MARK).exists() and not hasattr(builtins, "PWNED")
    control = "import builtins\n" + "\n".join(PAYLOADS) + "\nassert builtins.PWNED == 1"
    subprocess.run([sys.executable, "-c", control], cwd=tmp_path, check=True)  # Python itself does run them
    assert (tmp_path / MARK).exists()


@pytest.mark.slow
def test_limits_against_denial_of_service():
    with pytest.raises(ExpressionError, match=f"larger than {MAX_EXPONENT}"):
        parse("3^3^3^3")
    with pytest.raises(ExpressionError, match="overflows"):
        parse("1e300^2")
    with pytest.raises(ExpressionError, match="too large"):
        parse("9" * 400)
    long_sum = "x" + "+x" * 3000  # a deep left spine: evaluated in a loop, not by recursion
    assert parse(long_sum, ["x"]).evaluate({"x": 1.0}) == 3001.0
    assert str(parse(long_sum, ["x"]).to_sympy()) == "3001*x"
    assert parse("x" + "*1" * 2000, ["x"]).evaluate({"x": 1.0}) == 1.0  # a long product, walked in a loop
    assert parse("x^100", ["x"]).evaluate({"x": 1.0}) == 1.0


@pytest.mark.parametrize(("text", "column", "says"), [
    # issue 26.9: nested powers passed the exponent limit, then sympy.expand ran out of memory
    ("((d+alpha+beta)^100)^100", 21, "this power may reach degree 10,000 when expanded (at most 100)"),
    ("(a+b+c+d+e)^100", 12, "this power may have 4,598,126 terms when expanded (at most 10,000)"),
    ("(d+1)^100*(d+1)^100", 10, "this product may reach degree 200"),
    ("(d+1)^60/(d+1)^60", 9, "this quotient may reach degree 120"),
    ("x" + "*x" * 150, 200, "this product may reach degree 101"),  # the 100th '*'
    ("(x+y+z)^40*(x+y+z)^40", 11, "this product may have 91,881 terms"),  # degree 80 in 3 names: C(83, 3)
])
def test_expansions_beyond_the_limits_are_refused_at_their_operator_before_anything_expands(text, column, says):
    with pytest.raises(ExpressionError, match=re.escape(says)) as info:
        parse(text)
    assert info.value.column == column


@pytest.mark.slow
def test_expansion_bounds_are_never_below_the_truth():
    import sympy as sp

    for text in ("(d+alpha+beta)^20", "(d+1)^50*(d-1)^50", "(x+y)^3*(x-y)^2/(x+2)", "sin(x+y)^3*(x+y)^2",
                 "(x+y)^2.5", "v*sin(alpha)/d + (d+alpha)^4", "x^y + (x+1)^3"):
        e = parse(text)
        size = e.size()
        expanded = sp.expand(e.to_sympy())
        numer, denom = sp.fraction(sp.cancel(expanded))
        terms = max(len(sp.Add.make_args(sp.expand(numer))), len(sp.Add.make_args(expanded)))
        assert terms <= size.terms, (text, terms, size)
        for s in expanded.free_symbols:
            assert len(sp.Add.make_args(sp.expand(sp.diff(expanded, s)))) <= size.dterms, (text, s, size)
        if expanded.is_polynomial():
            assert sp.Poly(expanded).total_degree() <= size.degree, (text, size)
    assert parse("(d+alpha+beta)^100").size().terms == 5151  # exact for a multinomial: C(102, 2)


def test_sizes_compose_for_substituted_formulas():
    v = parse("(d+alpha+beta)^10").size()
    plant = parse("-v*cos(alpha)")
    combined = plant.size({"v": v})
    assert combined.degree == 11 and combined.terms == v.terms
    assert (combined * combined).degree == 22 and combined.power(2).terms >= v.power(2).terms


def test_a_long_payload_is_shown_around_its_problem_never_whole():
    text = "d+" * 4990 + "d$"
    with pytest.raises(ExpressionError) as info:
        parse(text)
    message = str(info.value)
    assert "unexpected character '$' at column 9982" in message and "d$" in message
    assert "(9,982 characters)" in message and len(message) < 200


GRAMMAR_CHARS = set("0123456789.eE+-*/^(), \t\r\n_") | set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ")
_python_chars = "xyz0123456789.eE+-*/^(),_ \t\n[]'\"@%:;=<>!~&|{}#\\$`?"


@pytest.mark.slow
@given(st.text(max_size=40) | st.text(alphabet=_python_chars, max_size=40))
@fuzz_settings(400)
def test_any_text_parses_or_fails_with_a_column_inside_it(text):
    try:
        expr = parse(text, SYMBOLS)
    except ExpressionError as exc:  # never another exception type
        assert 1 <= exc.column <= len(text) + 1
        return
    assert set(text) <= GRAMMAR_CHARS and expr.names <= set(SYMBOLS)
