"""Which posts the collisions of a racing study hit: lit, dark but lit before, or never lit.

    python docs/racing_collisions.py [docs/racing/race.csv]

Replays every run of the study with a collision (`studies.racing.race_scenario`: the
same layout, autopilot and seed, so the same run) and, at each collision, looks at the
hit beacon's lamp: "lit" (the camera could see it), "seen" (dark, but lit earlier: a
beacon touched or a gate passed), or
"never-lit" (dark since the start: a later stage's beacon, which the camera cannot see).
Prints one line per run: task, identities, autopilot, seed, collisions, then each
collision's kind.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import beaconbot  # noqa: F401  (first: it pins numpy's kernels)
import numpy as np

from beaconbot.episode.loop import Episode
from beaconbot.studies.racing import race_scenario

ROOT = Path(__file__).resolve().parents[1]


def hit_posts(task: str, identities: bool, autopilot: str, seed: int) -> list[str]:
    """The kind of each post the run hit, in order."""
    sc = race_scenario(task, identities, autopilot, seed)
    ep = Episode(sc, filters=())
    t, ever, seen, out = ep.task, np.zeros(len(sc.beacons), bool), 0, []
    running = True
    while running:
        running = ep.step()
        ever |= t.shown
        hits = [e for e in t.referee.events if e.kind == "collision"]
        for e in hits[seen:]:
            i = e.beacons[0]
            out.append("lit" if t.shown[i] else ("seen" if ever[i] else "never-lit"))
        seen = len(hits)
    return out


def main(path: str) -> None:
    for r in csv.DictReader(open(path)):
        if int(r["collisions"]) > 0:
            kinds = hit_posts(r["task"], r["identities"] == "True", r["autopilot"],
                              int(r["seed"]))
            print(r["task"], r["identities"], r["autopilot"], r["seed"], r["collisions"],
                  " ".join(kinds), flush=True)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(ROOT / "docs" / "racing" / "race.csv"))
