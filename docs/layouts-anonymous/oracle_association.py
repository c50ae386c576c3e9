"""Diagnostic: the anonymous snake with the tracker's association replaced by the truth.

The same tracker, binder (`onboard.tracking.binding`, "gates" mode) and planner run on
the same random layouts, camera and seeds as `docs/layouts-anonymous/`, but the tracker's
data associator is `TruthAssociator`: each bearing goes to its own beacon's track (a
track per beacon, started at its first bearing with the tracker's inverse-depth prior,
confirmed and deleted by the tracker's own rules) and clutter is dropped. The camera
gives the bearings' identities for it; nothing else of the robot sees them. What is left
of the failures is the binder's and the planner's; the rest of the gap to this figure is
the tracker's association. The associator is one constructor argument of the tracker
(`onboard.build.build_parts(..., associator=...)`), so no code is patched.

Usage: .venv/bin/python docs/layouts-anonymous/oracle_association.py [FIRST LAST]
(layouts FIRST..LAST-1, default 0 100; 2 worker processes, about 1.5 min on 2 cores)
"""
import sys
from concurrent.futures import ProcessPoolExecutor

CAMERA = {"identities": False, "fov_deg": 60.0, "detection_probability": 0.9,
          "clutter_rate": 1.0}


def truth_autopilot(scenario, me):
    """The shipped autopilot on the anonymous-bearings tracker, association by the truth."""
    from beaconbot.onboard.autopilot import Autopilot
    from beaconbot.onboard.build import build_parts
    from beaconbot.onboard.tracking.associator import TruthAssociator
    return Autopilot(**build_parts(scenario, me, tracked=True, associator=TruthAssociator()))


def one(seed: int):
    from beaconbot.episode.loop import run_episode
    from beaconbot.studies.layouts import random_layout
    sc = random_layout("snake", seed, camera=CAMERA | {"identities": True})
    ref = run_episode(sc, autopilot=truth_autopilot).referee
    return seed, bool(ref.done and ref.collisions == 0)


if __name__ == "__main__":
    first, last = (int(v) for v in sys.argv[1:3]) if len(sys.argv) > 2 else (0, 100)
    with ProcessPoolExecutor(2) as ex:
        r = list(ex.map(one, range(first, last)))
    print(f"snake, association by the truth: {sum(ok for _, ok in r)} of {len(r)} succeed;",
          "failed:", [s for s, ok in r if not ok])
