"""A study's spec (the TOML file :mod:`hm440.sweep` documents): read and
checked, the nominal values, and the cases the sampling method gives."""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import pathlib
import tomllib

METHODS = ("grid", "list", "lhs", "monte_carlo")
#: ``ssp = "builtin:ClosedLoop12.ssp"``: the package this hm440 builds, made
#: once into DIR/package/ (so a shipped study needs nothing else)
BUILTIN = "builtin:"
BUILTIN_PACKAGES = ("HM440.ssp", "ClosedLoop12.ssp")
FIXED = ("values", "scale")
RANDOM = ("uniform", "normal", "scale_uniform")


class SpecError(ValueError):
    """The study spec is not usable (named in the message)."""


# -- the spec ------------------------------------------------------------------
def small_version(spec_path, out_path, n: int = 8) -> pathlib.Path:
    """A small copy of a study for ``hm440 reproduce --studies``: sampled
    studies cut to ``n`` cases (same seed), grids as they are; the copy
    resolves its package against the original's folder."""
    path = pathlib.Path(spec_path)
    text = path.read_text()
    spec = tomllib.loads(text)
    if spec.get("sampling", {}).get("method") in ("lhs", "monte_carlo"):
        import re

        text = re.sub(r"(?m)^n\s*=\s*\d+", f"n = {n}", text)
    if not str(spec["ssp"]).startswith(BUILTIN) and not pathlib.Path(spec["ssp"]).is_absolute():
        text = text.replace(f'"{spec["ssp"]}"', f'"{(path.parent / spec["ssp"]).resolve()}"', 1)
    out = pathlib.Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return out


def load_spec(path) -> dict:
    """The spec as a dict with ``ssp`` resolved against the spec's folder;
    SpecError for anything missing or malformed."""
    path = pathlib.Path(path)
    try:
        text = path.read_text()
        spec = tomllib.loads(text)
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise SpecError(f"{path}: {e}") from None
    spec["_text"] = text
    if "ssp" not in spec:
        raise SpecError(f"{path}: no ssp = \"...\" (the package to run)")
    if not str(spec["ssp"]).startswith(BUILTIN):
        ssp = pathlib.Path(spec["ssp"])
        spec["ssp"] = str(ssp if ssp.is_absolute() else (path.parent / ssp).resolve())
    elif spec["ssp"][len(BUILTIN):] not in BUILTIN_PACKAGES:
        raise SpecError(f"ssp {spec['ssp']!r}: the built-in packages are "
                        + ", ".join(BUILTIN + n for n in BUILTIN_PACKAGES))
    sampling = spec.setdefault("sampling", {})
    method = sampling.setdefault("method", "grid")
    if method not in METHODS:
        raise SpecError(f"sampling.method {method!r}: one of {', '.join(METHODS)}")
    params = spec.get("parameters") or {}
    if not params:
        raise SpecError(f"{path}: no [parameters] to vary")
    for key, entry in params.items():
        for k in (key, *entry.get("also", ())):
            if not k.partition(".")[2]:
                raise SpecError(f"parameter {k!r}: name it component.name")
        unknown = set(entry) - {*FIXED, *RANDOM, "also"}
        if unknown:
            raise SpecError(f"parameter {key!r}: unknown {', '.join(sorted(unknown))}")
        kinds = [k for k in (*FIXED, *RANDOM) if k in entry]
        if len(kinds) != 1:
            raise SpecError(f"parameter {key!r}: give exactly one of "
                            f"{', '.join(FIXED + RANDOM)}, got {sorted(entry)}")
        wanted = FIXED if method in ("grid", "list") else RANDOM
        if kinds[0] not in wanted:
            raise SpecError(f"parameter {key!r}: {kinds[0]} does not fit sampling {method!r} "
                            f"(use {' or '.join(wanted)})")
    if method in ("lhs", "monte_carlo") and not (isinstance(sampling.get("n"), int)
                                                 and sampling["n"] > 0):
        raise SpecError(f"sampling.n must be a positive integer for {method}")
    if method == "list":
        lengths = {len(next(iter(e.values()))) for e in params.values()}
        if len(lengths) != 1:
            raise SpecError(f"sampling 'list': every parameter needs as many values "
                            f"(got lengths {sorted(lengths)})")
    spec.setdefault("metrics", [])
    if not spec["metrics"]:
        raise SpecError(f"{path}: no metrics = [...] to collect (keys of metrics.json)")
    spec.setdefault("timeout", 600.0)
    spec.setdefault("kind", "auto")
    if spec["kind"] not in ("auto", "closed_loop", "open_loop"):
        raise SpecError(f"kind {spec['kind']!r}: auto, closed_loop or open_loop")
    return spec


def nominal_values(spec) -> dict:
    """{parameter: nominal value} for the spec's parameters: the SSD's bound
    value (component level, then system level), else the FMU's start."""
    from fmpy import read_model_description

    from .cosim.master import System

    out = {}
    keys = [k for key, e in spec["parameters"].items() for k in (key, *e.get("also", ()))]
    with System(spec["ssp"], spec.get("ssd")) as system:
        starts = {}
        for key in keys:
            comp, _, name = key.partition(".")
            if comp not in system.components:
                raise SpecError(f"parameter {key!r}: no component {comp!r} in the SSD "
                                f"(it has {', '.join(system.components)})")
            if comp not in starts:
                md = read_model_description(str(system.fmu_path(comp)))
                starts[comp] = {v.name: v for v in md.modelVariables}
            v = starts[comp].get(name)
            if v is None or v.causality != "parameter":
                raise SpecError(f"parameter {key!r}: {comp} has no parameter {name!r}")
            value = _number(v.start)
            for b in system.components[comp]["bindings"]:
                if name in b:
                    value = _number(b[name][1])
            for b in system.system_bindings:
                if key in b:
                    value = _number(b[key][1])
            out[key] = value
    return out


def _number(x) -> float:
    """A parameter's value as a number (Booleans as 0/1; None: NaN)."""
    if x is None:
        return math.nan
    if isinstance(x, str) and x.lower() in ("true", "false"):
        return 1.0 if x.lower() == "true" else 0.0
    return float(x)


def cases(spec, nominal: dict | None = None) -> list[dict]:
    """Every case of the study: [{parameter: value}] in a fixed order (the
    same spec gives the same cases: seeded), with the "also" parameters of
    each axis set alongside."""
    nominal = nominal if nominal is not None else nominal_values(spec)
    for key, e in spec["parameters"].items():
        if any(k in e for k in ("scale", "scale_uniform")) and not nominal[key]:
            raise SpecError(f"parameter {key!r}: a scale of a zero nominal; give values")
    out = []
    for case in _axes(spec, nominal):
        full = dict(case)
        for key, e in spec["parameters"].items():
            relative = any(k in e for k in ("scale", "scale_uniform"))
            for k in e.get("also", ()):
                full[k] = (case[key] / nominal[key] * nominal[k]) if relative else case[key]
        out.append(full)
    return out


def _axes(spec, nominal: dict) -> list[dict]:
    """The cases' values of the spec's own parameters (its axes)."""
    import numpy as np

    params = spec["parameters"]
    keys = list(params)
    s = spec["sampling"]
    method = s["method"]

    def fixed(key):
        e = params[key]
        if "values" in e:
            return [float(v) for v in e["values"]]
        return [float(f) * nominal[key] for f in e["scale"]]

    if method == "grid":
        return [dict(zip(keys, combo)) for combo in itertools.product(*(fixed(k) for k in keys))]
    if method == "list":
        return [dict(zip(keys, combo)) for combo in zip(*(fixed(k) for k in keys))]
    n, seed = s["n"], s.get("seed", 0)
    if method == "lhs":
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=len(keys), seed=seed).random(n)
    else:
        u = np.random.default_rng(seed).random((n, len(keys)))
    out = []
    for row in u:
        case = {}
        for k, q in zip(keys, row):
            e = params[k]
            if "uniform" in e:
                lo, hi = e["uniform"]
                case[k] = lo + q * (hi - lo)
            elif "scale_uniform" in e:
                lo, hi = e["scale_uniform"]
                case[k] = nominal[k] * (lo + q * (hi - lo))
            else:
                from scipy.stats import norm

                m, sd = e["normal"]
                case[k] = float(norm.ppf(q, loc=m, scale=sd))
            case[k] = float(case[k])
        out.append(case)
    return out


def case_id(params: dict) -> str:
    """A stable name of a case (its parameters' values)."""
    text = json.dumps(sorted(params.items()), separators=(",", ":"))
    return hashlib.sha1(text.encode()).hexdigest()[:16]
