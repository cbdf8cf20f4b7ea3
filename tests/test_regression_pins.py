"""Regression pins (issue 15, item 4): our own results that the thesis does
not give (every shift's times, energy and peak; the vehicle speed at every
whole second; the closed loop's t1, end, phi, Delta, errors), pinned in
tests/regression_pins.json.  Labelled regression, not thesis: a change that
moves one beyond its tolerance fails here and names it; re-pin with
`python -m hm440.pins --write` when the move is intended, and say why in the
commit."""
import json

import pytest

from hm440 import pins
from hm440.params import DEFAULT, with_values


@pytest.fixture(scope="module")
def pinned():
    return json.loads(pins.PIN_FILE.read_text())["pins"]


def test_no_pinned_result_moved(pinned):
    bad = pins.moved(pinned, pins.compute())
    assert not bad, "regression pins moved:\n" + "\n".join(bad)


def test_removing_the_aerodynamic_road_load_moves_the_pins(pinned):
    """The change no thesis comparison caught (issue 15): without the
    aerodynamic term the 2-3 and 3-4 commands come later; the pins say so."""
    p = with_values(DEFAULT, {"driveline.load_c2": 0.0})
    bad = pins.moved(pinned, pins.compute(p))
    names = {b.split(":")[0] for b in bad}
    assert "open_loop.2-3.command_time" in names and "open_loop.3-4.command_time" in names, bad


def test_the_tolerance_rule():
    pin = {"x": {"value": 1.0, "kind": "time"}}
    assert pins.moved(pin, {"x": (1.0 + 1.5e-4, "time")}) == []
    assert pins.moved(pin, {"x": (1.0 + 3e-4, "time")})
    assert pins.moved(pin, {}) and pins.moved({}, {"x": (1.0, "time")})
