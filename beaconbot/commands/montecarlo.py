"""`beaconbot montecarlo SCENARIO --runs N --out DIR`: repeated episodes with different
seeds (run i: seed + i).

Default engine (`--engine estimator`, task estimate): the estimator alone on the
scenario's kinematic motion, statistics per filter against the Cramer-Rao bound; writes
montecarlo.csv, summary.json and montecarlo.png into DIR.

`--engine batch` (any task): closed-loop physics episodes stepped together on
mujoco.batch.Batch, each with its own seed and -- unless `--layout scenario` -- its own
random layout (its task's: beacon and estimate move the scenario's beacons and start;
gates, snake, heap, map and figure_eight draw a competition layout); writes episodes.csv
(one row per episode: seed, layout, outcome, time, ...) and summary.json (success rate,
times, failures). Each episode equals `beaconbot run` of its layout and seed; the exit
status is 1 when one of them did not achieve its task (0 when all did, 2 on bad input)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

from beaconbot.config.cost import check_runs_affordable, estimate_cost, estimator_run_bytes
from beaconbot.errors import BeaconbotError
from beaconbot.io.files import OutputFolder

ENGINES = ("estimator", "batch")
#: the most runs one command makes (each is a seed; more is a sweep, not a Monte Carlo)
MAX_RUNS = 1_000_000
#: what montecarlo writes into --out (and removes from an earlier run)
MONTECARLO_OUTPUTS = ("montecarlo.csv", "summary.json", "montecarlo.png", "episodes.csv")
LAYOUTS = ("random", "scenario")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("montecarlo", help="Monte Carlo of an estimate scenario, or "
                              "closed-loop episodes on the batch engine",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter,
                              epilog="examples:\n"
                                     "  beaconbot montecarlo scenarios/fig6-spin.toml --runs 500 "
                                     "--out out/mc\n"
                                     "  beaconbot montecarlo scenarios/beacon.toml --engine batch "
                                     "--runs 256 --out out/mc-beacon")
    p.add_argument("scenario", help="scenario file (task = \"estimate\"; any task with "
                                    "--engine batch)")
    p.add_argument("--runs", type=int, default=500, help="number of runs (default 500)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plot")
    p.add_argument("--engine", default="estimator", choices=ENGINES,
                   help="estimator: the filters alone, no physics (default); batch: "
                        "closed-loop physics episodes on mujoco.batch")
    p.add_argument("--layout", default=None, choices=LAYOUTS,
                   help="--engine batch: a random layout per episode (default) or the "
                        "scenario's for all")
    p.add_argument("--duration", type=float, default=None,
                   help="--engine batch: s of each episode at most (default: the scenario's)")
    p.add_argument("--threads", type=int, default=None,
                   help="--engine batch: Batch threads (default: all CPUs)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from beaconbot.config.load import load_scenario

    if args.runs < 1:
        raise BeaconbotError(f"--runs: must be >= 1, got {args.runs}")
    if args.seed is not None and args.seed < 0:
        raise BeaconbotError(f"--seed: must be >= 0, got {args.seed}")
    engine = getattr(args, "engine", "estimator")
    if engine != "batch":
        for opt in ("layout", "duration", "threads"):
            if getattr(args, opt, None) is not None:
                raise BeaconbotError(f"--{opt}: only with --engine batch")
    duration = getattr(args, "duration", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise BeaconbotError(f"--duration: must be a finite number > 0, got {duration}")
    if args.runs > MAX_RUNS:
        raise BeaconbotError(f"--runs: at most {MAX_RUNS:,}, got {args.runs:,}")
    sc = load_scenario(args.scenario)
    folder = OutputFolder(args.out, MONTECARLO_OUTPUTS).check()
    if engine == "batch":
        return _run_batch(args, sc, folder)
    from beaconbot.studies.montecarlo import run_montecarlo, write_outputs

    if sc.task != "estimate":
        raise BeaconbotError(f"{args.scenario}: task: montecarlo needs task = \"estimate\", got "
                             f"{sc.task!r} (closed-loop tasks: --engine batch)")
    check_runs_affordable(sc, args.runs, per_run=estimator_run_bytes(sc))
    with folder:
        res = run_montecarlo(sc, args.runs, seed=args.seed)
        summary = write_outputs(res, args.out, plots=not args.no_plots)
    best = summary["best_filter"]
    h = summary["filters"][best]
    print(f"{args.runs} runs in {res.elapsed_s:.2f} s; best filter {best}: final RMSE "
          f"{_num(h['final_rmse_m'], '.4f')} m = {_num(h['final_rmse_over_crlb'], '.2f')} x "
          f"CRLB, NEES in the 95% band {_num(h['nees_in_band_fraction'], '.0%')} of the "
          f"time; wrote {args.out}")
    for name, f in summary["filters"].items():
        if name.startswith("_"):
            continue
        print(f"  {name:6s} RMSE/CRLB {_num(f['final_rmse_over_crlb'], '.2f')}  NEES "
              f"{_num(f['final_nees'], '.1f')}  range bias {_num(f['final_range_bias_m'], '+.4f')}"
              f" m  converged {f['convergence_time_s'] if f['convergence_time_s'] is not None else 'never'}",
              file=sys.stdout)
    return 0


def _num(v, spec: str) -> str:
    """A summary number for the terminal ("undefined" where summary.json has null)."""
    return "undefined" if v is None else format(v, spec)


def _run_batch(args, sc, folder) -> int:
    from beaconbot.studies.montecarlo_loop import (
        run_loop_montecarlo,
        write_loop_outputs,
    )

    if args.threads is not None and args.threads < 0:
        raise BeaconbotError(f"--threads: must be >= 0, got {args.threads}")
    quiet = getattr(args, "quiet", False)
    log = None if quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    one = sc if args.duration is None else dataclasses.replace(
        sc, duration=min(sc.duration, args.duration))
    check_runs_affordable(one, args.runs, per_run=estimate_cost(one).memory_total)
    with folder:
        out = run_loop_montecarlo(sc, args.runs, seed=args.seed,
                                  random_layout=(args.layout or "random") == "random",
                                  duration=args.duration, nthread=args.threads or 0, log=log)
        s = write_loop_outputs(sc, out, args.out)
    if not quiet:
        t = s["time_s_completed"]
        lo, hi = s["success_rate_95"]
        print(f"{s['runs']} closed-loop episodes of {sc.name} in {s['wall_s']:.1f} s "
              f"({s['physics_steps_per_s']:.0f} physics steps/s): success {s['success']}/"
              f"{s['runs']} = {100 * s['success_rate']:.1f}% (95%: {100 * lo:.1f}-{100 * hi:.1f}%)"
              + (f", median time {t['median']:.2f} s" if t else "") + f"; wrote {args.out}")
    if s["success"] < s["runs"]:     # exit 1, as for `run`: some episodes fell short
        print(f"beaconbot montecarlo: {s['runs'] - s['success']} of {s['runs']} episodes did "
              f"not achieve their task (see {args.out}/episodes.csv)", file=sys.stderr)
        return 1
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (the project CLI registers add_parser/run itself)."""
    parser = argparse.ArgumentParser(prog="beaconbot")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BeaconbotError as e:
        print(e.line(), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
