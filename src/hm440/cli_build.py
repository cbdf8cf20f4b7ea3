"""The commands that write the product: ``hm440 build`` (the FMUs and the
SSP packages, with a calibration) and ``hm440 ssp-sources`` (the ssp/
sources and calibrations/thesis.toml)."""
from __future__ import annotations

import pathlib
import sys


def _build(args) -> int:
    import tempfile

    from . import calibration as cal
    from .cosim import ssp
    from .fmu.build import ROOT, BuildError, build_all

    out = pathlib.Path(args.out)
    try:  # a calibration is checked before anything is built
        calib = cal.load(args.calibration) if args.calibration else None
        if calib is not None:
            cal.by_component(calib)
        built = build_all(out / "fmus", python=args.python)
    except (BuildError, cal.CalibrationError) as e:
        print(f"hm440 build: {e}", file=sys.stderr)
        return 2
    for f in built:
        print(f"wrote {f}")
    src = ROOT / "ssp"
    stale = [rel for rel, data in ssp.source_files().items()
             if not (src / rel).exists() or (src / rel).read_bytes() != data]
    if stale:
        print(f"hm440 build: ssp/ sources are not current ({', '.join(stale)}); "
              "run `hm440 ssp-sources`", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="hm440-calibrated-") as tmp:
        if calib is not None:  # the SSVs with the calibration's values
            src = pathlib.Path(tmp)
            ssp.write_sources(src, calib)
            for msg in ssp.scenario_fixed(calib):
                print(f"hm440 build: warning: {msg}", file=sys.stderr)
        for p in ssp.package_all(out, src, out / "fmus"):
            print(f"wrote {p}")
    return 0


def _ssp_sources(args) -> int:
    from .calibration import template
    from .cosim import ssp
    from .fmu.build import ROOT

    for p in ssp.write_sources(ROOT / "ssp"):
        print(f"wrote {p}")
    thesis = ROOT / "calibrations" / "thesis.toml"
    thesis.parent.mkdir(exist_ok=True)
    thesis.write_text(template())
    print(f"wrote {thesis}")
    return 0
