"""The glue's compiled get_real/set_real: plain attributes, matrix elements, bad calls."""

from __future__ import annotations

import pytest

from pendulum3d.fmus.glue import ModelSlave, Variable, matrix_parameter


class Glued(ModelSlave):
    """A slave with inputs, outputs, a 2x2 matrix parameter and a String parameter."""

    variables = (
        Variable("u", "input", 1.5, "V", "an input"),
        Variable("w", "input", -2.0, "V", "another input"),
        Variable("y", "output", 0.0, "m", "an output"),
        Variable("mode", "parameter", "fast", "", "a string", choices=("fast", "slow")),
        *matrix_parameter("K", (2, 2), "", "a gain"),
    )

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.y = self.K[0][0] * self.u + self.K[1][1] * self.w
        return True


@pytest.fixture
def slave():
    instance = Glued(instance_name="glued")
    references = {variable.name: reference for reference, variable in instance.vars.items()}
    return instance, references


def test_plain_attributes_are_read_and_written_in_the_order_asked(slave):
    instance, vr = slave
    assert instance.get_real([vr["w"], vr["u"], vr["y"]]) == [-2.0, 1.5, 0.0]
    instance.set_real([vr["w"], vr["u"]], [4.0, 3.0])
    assert (instance.u, instance.w) == (3.0, 4.0)
    instance.set_real([vr["w"], vr["u"]], [5.0, 6.0])  # the compiled writer, reused
    assert (instance.u, instance.w) == (6.0, 5.0)
    assert instance.get_real([vr["u"]]) == [6.0]  # one value still comes back as a list


def test_matrix_elements_mix_with_plain_attributes(slave):
    instance, vr = slave
    instance.set_real([vr["u"], vr["K[1,1]"], vr["K[2,2]"]], [2.0, 3, 0.5])
    assert instance.K == [[3.0, 0.0], [0.0, 0.5]]
    assert isinstance(instance.K[0][0], float)  # the element setter converts
    instance.do_step(0.0, 0.001)
    assert instance.get_real([vr["K[2,2]"], vr["y"], vr["K[1,1]"]]) == [0.5, 2.0 * 3.0 - 1.0, 3.0]


def test_empty_calls_do_nothing(slave):
    instance, _ = slave
    assert instance.get_real([]) == []
    instance.set_real([], [])
    assert (instance.u, instance.w) == (1.5, -2.0)


def test_bad_calls_raise(slave):
    instance, vr = slave
    with pytest.raises(ValueError):
        instance.set_real([vr["u"], vr["w"]], [1.0])  # fewer values than references
    with pytest.raises(KeyError, match="value reference"):
        instance.get_real([vr["u"], 999])
    with pytest.raises(KeyError, match="value reference"):
        instance.set_real([vr["mode"]], [1.0])  # a String is not a Real
    assert (instance.u, instance.w) == (1.5, -2.0)


class Failing(ModelSlave):
    variables = (Variable("y", "output", 0.0, "1", "steps taken"),)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if current_time >= 0.002:
            raise ZeroDivisionError("division by zero")
        self.y += 1.0
        return True


def test_a_step_that_raises_fails_and_so_does_every_later_one():
    """pythonfmu maps False to fmi2Discard (its only failure a Python slave can return):
    the exception is logged as fmi2Error and the instance takes no further step."""
    instance = Failing(instance_name="failing")
    assert instance.do_step(0.0, 0.001) and instance.do_step(0.001, 0.001)
    assert instance.do_step(0.002, 0.001) is False
    assert instance.do_step(0.003, 0.001) is False  # a retry, as fmi2Discard allows
    assert instance.y == 2.0
    messages = [(m.status, m.msg) for m in instance.log_queue]
    assert messages == [
        (3, "doStep at t = 0.002 s failed: ZeroDivisionError: division by zero"),
        (3, "doStep at t = 0.003 s refused: the step at t = 0.002 s failed"),
    ]
