"""`beaconbot montecarlo SCENARIO --runs N --out DIR`: repeated estimate episodes with
different seeds (run i: seed + i), statistics per filter against the Cramer-Rao bound.
Writes montecarlo.csv, summary.json and montecarlo.png into DIR."""

from __future__ import annotations

import argparse
import sys

from beaconbot.errors import BeaconbotError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("montecarlo", help="Monte Carlo of an estimate scenario",
                              description=__doc__)
    p.add_argument("scenario", help="scenario file (task = \"estimate\")")
    p.add_argument("--runs", type=int, default=500, help="number of runs (default 500)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plot")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from beaconbot.montecarlo import run_montecarlo, write_outputs
    from beaconbot.scenario import load_scenario

    if args.runs < 1:
        raise BeaconbotError(f"--runs: must be >= 1, got {args.runs}")
    if args.seed is not None and args.seed < 0:
        raise BeaconbotError(f"--seed: must be >= 0, got {args.seed}")
    sc = load_scenario(args.scenario)
    if sc.task != "estimate":
        raise BeaconbotError(f"{args.scenario}: task: montecarlo needs task = \"estimate\", got {sc.task!r}")
    res = run_montecarlo(sc, args.runs, seed=args.seed)
    summary = write_outputs(res, args.out, plots=not args.no_plots)
    best = summary["best_filter"]
    h = summary["filters"][best]
    print(f"{args.runs} runs in {res.elapsed_s:.2f} s; best filter {best}: final RMSE "
          f"{h['final_rmse_m']:.4f} m = {h['final_rmse_over_crlb']:.2f} x CRLB, NEES in the "
          f"95% band {100 * h['nees_in_band_fraction']:.0f}% of the time; wrote {args.out}")
    for name, f in summary["filters"].items():
        if name.startswith("_"):
            continue
        print(f"  {name:6s} RMSE/CRLB {f['final_rmse_over_crlb']:.2f}  NEES {f['final_nees']:.1f}"
              f"  range bias {f['final_range_bias_m']:+.4f} m  converged "
              f"{f['convergence_time_s'] if f['convergence_time_s'] is not None else 'never'}",
              file=sys.stdout)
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
