"""Expressions for `performance` and `output`: what they compute, which names they need, and every
construct they refuse (parsed against a whitelist, never evaluated as Python)."""

import numpy as np
import pytest

from cosim.common.expression import ExpressionError, parse_expression
from cosim.errors import BadInput
from cosim.fmi.plant import Plant
from cosim.spec.check import check_against
from cosim.spec.reader import load_spec
from tests.test_spec import ROOT, spec_text, write


def test_a_bare_name_is_that_variable():
    expression = parse_expression("F")
    assert expression.variable == "F" and expression.names == ("F",)
    assert expression.evaluate({"F": np.array([1.5, 2.0])}).tolist() == [1.5, 2.0]


def test_dotted_and_subscripted_names_are_fmu_names():
    expression = parse_expression("body.x[2] - arm.tip.y")
    assert expression.names == ("body.x[2]", "arm.tip.y")
    assert float(expression.evaluate({"body.x[2]": 3.0, "arm.tip.y": 1.25})) == 1.75


def test_the_oscillators_index_written_as_an_expression_equals_its_output_F():
    # Eq. 38: F = 0.5 sqrt(v3^2 + (x3 - r)^2), with r the reference at the final time
    expression = parse_expression("0.5*sqrt(v3**2 + (x3 - r)**2)")
    assert expression.names == ("v3", "x3", "r") and expression.plant_names == ("v3", "x3")
    rng = np.random.default_rng(1)
    v3, x3 = rng.normal(size=(2, 4, 5))
    value = expression.evaluate({"v3": v3, "x3": x3, "r": 1.0})
    assert value.shape == (4, 5)
    np.testing.assert_allclose(value, 0.5 * np.hypot(v3, x3 - 1.0), rtol=1e-15)


def test_every_operator_and_function_in_the_grammar():
    expression = parse_expression("-a + +b*2 - c/4 + a**2 + abs(-a) + exp(0) + sin(0) + cos(0)")
    a, b, c = 3.0, 0.5, 8.0
    assert float(expression.evaluate(lambda n: {"a": a, "b": b, "c": c}[n])) == pytest.approx(
        -a + b * 2 - c / 4 + a**2 + abs(-a) + 1 + 0 + 1, rel=1e-15)


def test_floating_point_faults_give_nan_not_exceptions():
    value = parse_expression("sqrt(x) + 1/y").evaluate({"x": np.array([-1.0, 4.0]),
                                                        "y": np.array([1.0, 0.0])})
    assert np.isnan(value[0]) and np.isinf(value[1])


@pytest.mark.parametrize("text, words", [
    ("", "empty"),
    ("F +", "not a valid expression"),
    ("__import__('os').system('true')", "unknown function"),
    ("F.__class__", None),  # a dotted name, refused later as unknown: never an attribute lookup
    ("log(F)", "unknown function log"),
    ("sqr(F)", "did you mean sqrt"),
    ("sqrt(F, 2)", "exactly one argument"),
    ("sqrt(x=F)", "exactly one argument"),
    ("'F'", "only numbers"),
    ("1j * F", "only numbers"),
    ("True + F", "only numbers"),
    ("F if F > 0 else 0", "not allowed"),
    ("F > 0", "not allowed"),
    ("F and G", "not allowed"),
    ("F % 2", "not allowed"),
    ("F // 2", "not allowed"),
    ("[F]", "not allowed"),
    ("lambda: F", "not allowed"),
    ("F[G]", "not allowed"),
    ("sqrt", "is a function"),
    ("(sqrt)(F)", None),
    ("x" * 3000, "longer than"),
    ("(" * 400 + "F" + ")" * 400, None),
])
def test_what_is_refused(text, words):
    if words is None:  # either refused or a harmless name; never executed
        try:
            expression = parse_expression(text)
        except ExpressionError:
            return
        assert all(isinstance(n, str) for n in expression.names)
        return
    with pytest.raises(ExpressionError, match=words):
        parse_expression(text)


def test_unknown_names_come_with_the_closest_known_ones():
    expression = parse_expression("0.5*sqrt(v3**2 + (x_3 - r)**2)")
    with pytest.raises(BadInput, match=r"no variable 'x_3' .*did you mean 'x3'"):
        expression.check_names(["x1", "x2", "x3", "v3"])
    expression.check_names(["x3", "x_3", "v3"])  # r is always known: the final reference


def _spec_with(tmp_path, **plant):
    text = spec_text()
    for key, value in plant.items():
        text = text.replace(f'{key} = "{dict(output="y", performance="F")[key]}"',
                            f"{key} = {value!r}".replace("'", '"'), 1)
    return write(tmp_path, text)


def test_spec_parses_expressions_and_names_the_key_and_line(tmp_path):
    with pytest.raises(BadInput, match=r"plant\.performance \(line \d+\): .*not a valid expression"):
        load_spec(_spec_with(tmp_path, performance="sqrt(F"))
    with pytest.raises(BadInput, match=r"plant\.output \(line \d+\): .*unknown function"):
        load_spec(_spec_with(tmp_path, output="max(y)"))


def test_spec_checks_expression_names_against_the_fmu(tmp_path):
    spec = load_spec(_spec_with(tmp_path, performance="0.5*sqrt(v3**2 + (x33 - r)**2)"))
    with Plant(ROOT / "fmus" / "ThreeMassOscillator.fmu") as plant:
        with pytest.raises(BadInput, match=r"plant\.performance \(line \d+\): .*no variable 'x33'"
                                           r".*did you mean 'x3'"):
            check_against(spec, plant)
        good = load_spec(_spec_with(tmp_path, performance="0.5*sqrt(v3**2 + (x3 - r)**2)",
                                    output="x3 - 0*x1"))
        check_against(good, plant)
    assert good.performance_expression.plant_names == ("v3", "x3")
    assert good.output_expression.names == ("x3", "x1")
