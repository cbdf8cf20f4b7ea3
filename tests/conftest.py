import pytest

from hm440.params import DEFAULT
from hm440.physics.gearbox import GearboxSolver


@pytest.fixture(scope="session")
def params():
    return DEFAULT


@pytest.fixture(scope="session")
def solver(params):
    return GearboxSolver(params)


def _build(tmp_path_factory, python: bool):
    from hm440.cosim import ssp
    from hm440.fmu.build import ROOT, build_all

    out = tmp_path_factory.mktemp("built-python" if python else "built")
    build_all(out / "fmus", progress=lambda *a: None, python=python)
    pkgs = ssp.package_all(out, ROOT / "ssp", out / "fmus")
    return {"fmus": out / "fmus", "build": "python" if python else "native",
            **{p.name: p for p in pkgs}}


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """The default build (the plant native, the Controller Python): the four
    FMUs and the SSP packages, built once for the session: {"fmus": dir,
    "build": "native", "HM440.ssp": path, "ClosedLoop12.ssp": path, ...}."""
    return _build(tmp_path_factory, python=False)


@pytest.fixture(scope="session")
def built_python(tmp_path_factory):
    """``hm440 build --python``: all four FMUs with pythonfmu, laid out as
    :func:`built` ("build": "python")."""
    return _build(tmp_path_factory, python=True)


@pytest.fixture(scope="session", params=["native", "python"])
def any_build(request):
    """Each build in turn: a test of FMU behaviour runs on both."""
    return request.getfixturevalue("built" if request.param == "native" else "built_python")


@pytest.fixture(scope="session")
def short_reproduction(tmp_path_factory):
    """``hm440 reproduce --out DIR --short``, run once for the session:
    (DIR, what it printed)."""
    import contextlib
    import io

    from hm440.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "out"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["reproduce", "--out", str(out), "--short"])
    assert rc == 0, buf.getvalue()[-3000:]
    return out, buf.getvalue()
