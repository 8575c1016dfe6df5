"""Formulas in stability.lyapunov's params are mathematics: bad ones are config errors, none runs code."""

from __future__ import annotations

import pytest
import sympy as sp

from pipeline.config import load_pipeline
from pipeline.errors import ConfigError
from plugins.stability.plants import closed_loop, parse_formula, plant_from_spec, symbol
from plugins.stability.stages import LyapunovParams
from tests.robustness.helpers import builtin_pm

PWNED = "__import__('os').system('touch pwned') or d/K"


def load(tmp_path, with_: str) -> ConfigError:
    (tmp_path / "pyproject.toml").touch()
    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\nstages:\n  - id: lyap\n    uses: stability.lyapunov\n"
                   f"    with:\n{with_}")
    with pytest.raises(ConfigError) as info:
        load_pipeline(cfg, builtin_pm())
    return info.value


def test_the_issues_payload_is_a_positioned_config_error_and_creates_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = load(tmp_path, f'      controller: {{v: "{PWNED}", omega: "beta/2 - alpha/4"}}\n')
    text = str(err)
    assert "s.yaml:6:23: [stage 'lyap'] parameter 'controller.v'" in text
    assert "'__import__' is not an allowed function" in text and "at column 1" in text
    assert not (tmp_path / "pwned").exists()


@pytest.mark.parametrize(("with_", "at", "says"), [
    ('      candidate: "d**2 + K.__class__"\n', '"d**2', "unexpected character '.' at column 9"),
    ('      candidate: "d**2 + x"\n', '"d**2', "unknown name 'x' (declared: K, alpha, beta, d) at column 8"),
    ("      plant: {d: -v*cos(alpha), alpha: 'omega[0]', beta: -v*sin(alpha)/d}\n", "'omega",
     "unexpected character '[' at column 6"),
    ("      plant: {d: -v*cos(alpha), alpha: omega + L, beta: -v*sin(alpha)/d}\n", "omega +",
     "unknown name 'L' (declared: K, alpha, beta, d, omega, v) at column 9"),
    ("      controller: {v: d/K, omega: 'lambda: 1'}\n", "'lambda", "unexpected character ':' at column 7"),
    ("      controller: {v: d/K, omega: eval(beta)}\n", "eval", "'eval' is not an allowed function"),
    ("      controller: {v: d/K, omega: (beta for x in y)}\n", "(beta", "expected ')', found 'for' at column 7"),
    ("      sweep: {'K; x': [1, 2, 1]}\n", "[1", "'K; x' is not a symbol name"),
])
def test_bad_formulas_name_file_line_column_and_the_column_inside(tmp_path, with_, at, says):
    text = str(load(tmp_path, with_))
    assert f"s.yaml:6:{with_.index(at) + 1}: [stage 'lyap']" in text and says in text, text


def test_declared_free_parameters_are_accepted_everywhere():
    params = LyapunovParams(plant={"d": "-v*cos(alpha)", "alpha": "omega + L*v", "beta": "-v*sin(alpha)/d"},
                            controller={"v": "d/K", "omega": "beta/2 - G*alpha"}, candidate="d^2 + G*alpha^2",
                            values={"L": 0.0, "G": 0.25})
    assert params.values == {"L": 0.0, "G": 0.25}
    # the default controller (replaced by upstream models) names K; a sweep over another name is fine
    LyapunovParams(sweep={"G": [0.1, 0.5, 0.1]}, values={"K": 1.0})
    LyapunovParams(sweep={"G": [0.1, 0.5, 0.1]}, candidate="quadratic")


def test_parsed_formulas_equal_the_sympy_expressions_they_denote():
    d, alpha, beta, v, k = (symbol(n) for n in ("d", "alpha", "beta", "v", "K"))
    assert parse_formula("-v*sin(alpha)/d", "x") == -v * sp.sin(alpha) / d
    assert parse_formula("beta/2 - alpha/4 + d^2/K", "x") == beta / 2 - alpha / 4 + d**2 / k
    loop = closed_loop(plant_from_spec("paper"), {"v": "d/K", "omega": "beta/2 - alpha/4"})
    assert loop.params == (k,)
    with pytest.raises(ValueError, match="controller v: unexpected character"):
        closed_loop(plant_from_spec("paper"), {"v": "d/K; 1", "omega": "0"})


@pytest.mark.parametrize(("omega", "says"), [
    # issue 26.9: a MemoryError after 66 s at 7.2 GB, and still running after 600 s
    ("((d+alpha+beta)^100)^100", "this power may reach degree 10,000 when expanded (at most 100) at column 21"),
    ("(d+alpha+beta)^100", "a closed-loop equation may have 5,151 terms when expanded (at most 100)"),
])
def test_formulas_too_big_to_expand_are_positioned_config_errors(tmp_path, omega, says):
    text = str(load(tmp_path, f'      controller: {{v: d/K, omega: "{omega}"}}\n'))
    assert "s.yaml:6:35: [stage 'lyap'] parameter 'controller.omega'" in text and says in text, text


def test_the_v_dot_bound_blames_the_biggest_formula_and_keeps_reasonable_ones(tmp_path):
    text = str(load(tmp_path, '      candidate: "(d+alpha+beta)^60"\n      controller: {v: d/K, omega: beta/2}\n'))
    assert "s.yaml:6:18: [stage 'lyap'] parameter 'candidate': with this formula: V-dot may have" in text, text
    LyapunovParams(controller={"v": "d/K", "omega": "beta/2 - alpha/4 + (d+alpha+beta)^4/100"})  # accepted
    LyapunovParams(plant="unicycle", candidate="linearised",
                   controller={"v": "d/K", "omega": "beta/2 - alpha/4 + (d+alpha+beta)^12/100"})


@pytest.mark.slow
def test_undefined_constants_and_long_payloads_are_short_positioned_errors(tmp_path):
    text = str(load(tmp_path, '      controller: {v: "0*(1/0)", omega: beta/2}\n'))
    assert "s.yaml:6:23: [stage 'lyap'] parameter 'controller.v': division by zero at column 5" in text, text
    payload = "d+" * 4990 + "d$"
    text = str(load(tmp_path, f'      controller: {{v: "{payload}", omega: beta/2}}\n'))
    assert "unexpected character '$' at column 9982" in text and "(9,982 characters)" in text
    assert len(text) < 600, text


def test_upstream_models_too_big_to_expand_are_a_data_error_before_sympy(tmp_path):
    from pipeline import DataError, SimpleContext, Table
    from plugins.narmax.model import Model, models_to_frame
    from plugins.stability.stages import stability_lyapunov

    powers = [(i, j, k) for i in range(9) for j in range(9) for k in range(9) if 0 < i + j + k <= 8]
    terms = tuple("*".join(f"{n}(k)" + (f"^{p}" if p > 1 else "") for n, p in zip(("d", "alpha", "beta"), pw, strict=True) if p)
                  for pw in powers)  # 164 monomials of degree 1 to 8
    v = Model(output="v", terms=("d(k)",), coefficients=[0.1])
    w = Model(output="omega", terms=terms, coefficients=[1e-3] * len(terms))
    params = LyapunovParams(grid=5, sweep={"K": {"values": [8.0]}}, simulate=False, plot=False)
    with pytest.raises(DataError, match="the upstream models: a closed-loop equation may have 164 terms"):
        stability_lyapunov({"models": [Table(*models_to_frame([v, w]))]}, params, SimpleContext(files_dir=tmp_path))
