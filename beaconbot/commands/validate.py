"""`beaconbot validate [--out DIR | --update-report]`: MuJoCo against the reference models.

Runs the cases of `validation/cases.toml` (see `beaconbot.studies.validate`), writes
report.md, results.json, validation.rrd and plots to DIR (default out/validation;
`--update-report` writes the committed report in validation/report instead) and exits 0
when every case meets its tolerance, 1 when one misses, 2 on bad input (nothing run).
DIR is checked before the suite runs and claimed as `beaconbot run` claims its folder:
the earlier run's report, results, recording and plots are removed (a convergence study's
results are kept: without --convergence the report reuses them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "validate", help="model-comparison suite: MuJoCo vs the Appell/motor references",
        description="Simulate every validation case in MuJoCo and with the extended, the "
        "paper's and the kinematic reference models; write a report; exit non-zero when a "
        "case misses its tolerance.")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: out/validation)")
    p.add_argument("--update-report", action="store_true",
                   help="write the committed report, validation/report/")
    p.add_argument("--cases", type=Path, default=None,
                   help="cases file (default: validation/cases.toml)")
    p.add_argument("--model", type=Path, default=None,
                   help="MJCF scene to validate (default: models/scene.xml)")
    p.add_argument("--case", action="append", default=[], metavar="NAME",
                   help="run only this case (repeatable)")
    p.add_argument("--convergence", action="store_true",
                   help="also run the timestep x contact-stiffness convergence study (~1 min)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    return p


def run(args) -> int:
    from beaconbot.studies import validate

    from beaconbot.errors import BeaconbotError
    from beaconbot.io.files import OutputFolder

    quiet = getattr(args, "quiet", False)
    if getattr(args, "update_report", False):
        if args.out is not None:
            raise BeaconbotError("--update-report: writes validation/report; not with --out")
        out = validate.COMMITTED_REPORT
    else:
        out = Path("out/validation") if args.out is None else args.out
    folder = OutputFolder(out, VALIDATE_OUTPUTS).check()
    if args.cases is not None:
        validate.load_cases(args.cases)         # a bad cases file: exit 2 before writing
    with folder:
        return _run(args, validate, out, quiet)


#: what a validation run writes (and removes from an earlier one)
VALIDATE_OUTPUTS = ("report.md", "results.json", "validation.rrd", "case_*.png", "slip_*.png")


def _run(args, validate, out: Path, quiet: bool) -> int:
    res = validate.run_suite(cases=args.cases, model_path=args.model, out_dir=out,
                             only=args.case, convergence=args.convergence,
                             plots=not args.no_plots,
                             progress=None if quiet else (lambda s: print(s, flush=True)))
    from beaconbot.io.recording import write_validation_recording
    rrd = write_validation_recording(res, out / "validation.rrd")
    if not quiet:
        sm = validate.summary(res)
        e = sm["extended"]
        print(f"extended vs MuJoCo (worst no-slip case): position {100 * e['position_frac']:.3f} % "
              f"of path, heading {e['heading_max_deg']:.3f} deg, v {100 * e['v_frac']:.2f} %, "
              f"omega {100 * e['omega_frac']:.2f} % of peak")
        print(f"{'PASS' if res.passed else 'FAIL'}: {len(res.results)} cases in "
              f"{res.runtime_s:.1f} s; report {out / 'report.md'}; recording {rrd}")
    if not res.passed:
        print("beaconbot validate: cases missed their tolerance: "
              + ", ".join(sm_failed(res)), file=sys.stderr)
        return 1
    return 0


def sm_failed(res) -> list[str]:
    return [r.case.name for r in res.results if not r.passed]
