"""The exchange plan's batching: a set joins a later set of the same FMU and
type when no get of that FMU comes between (fewer FMI calls, the same values
before the same reads); the per-value exchange stays its oracle
(tests/test_ssp_master.py)."""
from hm440.cosim.exchange import Batch, _merged, plan


def _b(comp, kind, typ, keys, sources=None):
    return Batch(comp, kind, typ, [(comp, k) for k in keys],
                 None if kind == "get" else [("src", s) for s in sources])


def test_a_set_joins_the_next_set_of_its_fmu_across_other_fmus_calls():
    out = _merged([_b("ctl", "set", "Real", ["a"], ["x"]), _b("eng", "get", "Real", ["y"]),
                   _b("ctl", "set", "Boolean", ["f"], ["z"]), _b("ctl", "set", "Real", ["b"], ["y"]),
                   _b("ctl", "get", "Real", ["u"])])
    assert [(b.comp, b.kind, b.typ) for b in out] == [
        ("eng", "get", "Real"), ("ctl", "set", "Boolean"), ("ctl", "set", "Real"),
        ("ctl", "get", "Real")]
    assert out[2].keys == [("ctl", "a"), ("ctl", "b")]
    assert out[2].sources == [("src", "x"), ("src", "y")]


def test_a_get_of_the_same_fmu_keeps_the_sets_apart():
    batches = [_b("ctl", "set", "Real", ["a"], ["x"]), _b("ctl", "get", "Real", ["u"]),
               _b("ctl", "set", "Real", ["b"], ["y"])]
    assert _merged(batches) == batches


def test_the_plan_sets_each_fmu_and_type_once_per_point_where_it_can():
    """A consumer fed by two sources read in two rounds gets one set."""
    links = [(("a", "x"), ("c", "u")), (("b", "y"), ("c", "v")), (("a", "x"), ("b", "w"))]
    deps = {("b", "y"): {("b", "w")}, ("c", "out"): {("c", "u"), ("c", "v")}}
    out = plan("gauss-seidel", links, deps, lambda key: "Real", record=[("c", "out")])
    sets_c = [b for b in out if b.comp == "c" and b.kind == "set"]
    assert len(sets_c) == 1 and set(sets_c[0].keys) == {("c", "u"), ("c", "v")}
    # and before c's output is read
    assert out.index(sets_c[0]) < next(i for i, b in enumerate(out)
                                       if b.comp == "c" and b.kind == "get")
