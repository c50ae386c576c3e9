"""`beaconbot race`: the racing results table -- the paper's autopilot and the racer over
the same seeded random layouts.

For each case (beacon, gates, figure eight, snake and heap with the camera's identities,
snake and heap without) runs layouts 0..N-1 (`beaconbot.studies.layouts`, the camera at
5 Hz and 0.5 deg) with both autopilots and writes `race.csv` (one row per episode) and
`race.md`: per case, each autopilot's median task time over the minimum-time bound
(summary.json's time_over_lower_bound, successful runs), success rate and collisions,
and the racer's speed-up (the paper's median time over the racer's, on the layouts
both completed). A failure's seed re-runs it: `beaconbot race --cases gates --seeds S`."""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path



def _case_names():
    from beaconbot.studies.racing import CASES, case_name
    return {case_name(t, i).replace(" (anonymous)", "-anonymous"): (t, i) for t, i in CASES}


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("race", help="paper autopilot vs racer over seeded random layouts",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example: beaconbot race --n 100 --out out/race")
    p.add_argument("--cases", default=None,
                   help="comma-separated, of " + ", ".join(_case_names()) + " (default all)")
    p.add_argument("--n", type=int, default=100, help="layouts per case (seeds 0..n-1)")
    p.add_argument("--seeds", default=None, help="explicit comma-separated seeds instead of --n")
    p.add_argument("--autopilots", default="paper,racer", help="comma-separated (default both)")
    p.add_argument("--out", type=Path, default=Path("out/race"))
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    return p


def _job(args):
    from beaconbot.studies.racing import run_one
    return run_one(*args)


def run(args) -> int:
    from beaconbot.studies.racing import AUTOPILOTS
    from beaconbot.commands.layouts import choose, seed_list
    names = _case_names()
    picked = choose(args.cases or ",".join(names), tuple(names), "--cases", "case")
    aps = choose(args.autopilots, AUTOPILOTS, "--autopilots", "autopilot")
    seeds = seed_list(args)
    jobs = [(*names[c], a, s) for s in seeds for c in picked for a in aps]
    per_seed = len(picked) * len(aps)
    command = ("beaconbot race " + (f"--cases {','.join(picked)} " if args.cases else "")
               + (f"--seeds {args.seeds}" if args.seeds else f"--n {args.n}")
               + (f" --autopilots {args.autopilots}" if args.autopilots != "paper,racer" else ""))
    rows, bar, md = [], None, None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), unit="episode")
    args.out.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for r in pool.map(_job, jobs):
            rows.append(r)
            if bar is not None:
                bar.update(1)
            if len(rows) % per_seed == 0:
                # each layout done in every case: the outputs so far (a long run stopped
                # early leaves the table of the layouts it finished)
                md = _write(args.out, rows, command, len(rows) // per_seed, len(seeds),
                            set(aps) == set(AUTOPILOTS))
    if bar is not None:
        bar.close()
    if md is not None and not args.quiet:
        print(md)
    if not args.quiet:
        print(f"report: {args.out / 'race.md'}, {args.out / 'race.csv'}")
    return 0


def _write(out: Path, rows, command: str, done: int, total: int, both: bool):
    from beaconbot.io.outputs import atomic_write_text
    from beaconbot.studies.racing import COLUMNS, markdown, table
    lines = [",".join(COLUMNS)] + [",".join("" if r[c] is None else str(r[c]) for c in COLUMNS)
                                   for r in rows]
    atomic_write_text(out / "race.csv", "\n".join(lines) + "\n")
    if not both:
        return None
    md = markdown(table(rows), command)
    if done < total:
        md += f"\n(stopped early: {done} of {total} layouts per case done)\n"
    atomic_write_text(out / "race.md", "# Racing results\n\n" + md)
    return md
