"""Every constant the thesis prints for the model (Appendix I, the friction
law, the converter coefficients, the road load, the shaft spring) equals
the model's parameter, one table (hm440.thesis, transcribed separately from
hm440.params): a C4 piston area of 0.0087 instead of 0.0078, or any other
typo in either, fails here and names the entry and where it is printed."""
import pytest

from hm440.params import DEFAULT, flat_items
from hm440.thesis import APPENDIX_I, PRINTED

MODEL = dict(flat_items(DEFAULT))


@pytest.mark.parametrize("name", sorted(PRINTED))
def test_parameter_equals_the_printed_value(name):
    printed = PRINTED[name]
    assert name in MODEL, f"{name} ({printed.where}) is not a model parameter"
    assert MODEL[name] == printed.value, (
        f"{name}: model {MODEL[name]!r}, thesis {printed.value!r} {printed.unit} "
        f"({printed.where})")


def test_appendix_i_is_complete():
    """All of Appendix I: 7 inertias, 5 moduli, 4 plate clutches x 3, 2 bands
    x 3, vehicle mass and tire radius."""
    assert len(APPENDIX_I) == 7 + 5 + 12 + 6 + 2
    for group, n in (("inertias.", 7), ("planetary.", 5), ("clutches.", 18)):
        assert sum(k.startswith(group) for k in APPENDIX_I) == n, group
