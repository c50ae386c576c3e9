"""Faults injected into an episode (world side): camera blackouts, dead lamps, slippery
floor patches, a sagging supply, a seized wheel, and reporters for the camera model's own
dropouts, outliers and latency (docs/robustness.md).

Each fault is one object with its own state, a few optional hooks the episode calls at
fixed points of the control step, and a report entry (`faults.base`); they are registered
by name in `beaconbot.config.names.FAULTS`. May import `config`, `geometry`, `errors`
and numpy; it acts on the physics only through the `sim.physics.Physics` methods it is
handed, and never imports the robot's computer (`onboard`), the tasks or the episode.
"""
