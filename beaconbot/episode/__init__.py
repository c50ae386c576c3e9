"""The composer: one episode of a scenario, stepped (world side + robot side).

`loop.Episode` orders the calls of the world side (`task.EpisodeTask`: camera, faults,
referee, lamps, recorder, over `sim.physics.Physics`) and the robot's computer
(`onboard.autopilot.Autopilot`), one control step at a time; `loop.run_episode` runs
one to the end; `env.make_env` is the same episode as a dm_env environment through
dm_control; `batch` steps many episodes on `mujoco.batch`; `record` holds what an
episode leaves. The only package that imports both the robot side (`onboard`) and the
world side (`sim`, `tasks`, `faults`, `sensors`).
"""
