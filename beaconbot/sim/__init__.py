"""The world's physics: the MJCF robot and arena on MuJoCo (world side).

Owns every access to raw `mjModel` / `mjData`: loading and checking the model
(`model`), the robot's named state (`robot`), the reference parameters derived from the
compiled MJCF (`extract`), open-loop rollouts for validation (`rollout`), the arena with
its beacons (`world`), the episode's physics (`physics`, a `dm_control.mujoco.Physics`),
many episodes on `mujoco.batch` (`batch`), offscreen rendering (`render`) and the pixel
camera (`pixels`). May import `config`, `geometry`, `params`, `errors`, `sensors`
(the camera's hook protocols), MuJoCo and dm_control; nothing of the robot's computer
(`onboard`), the tasks, the faults or the episode.
"""

from beaconbot.sim.extract import Support, extract_params, extract_support
from beaconbot.sim.model import (
                                 DEFAULT_SCENE,
                                 Ids,
                                 ModelError,
                                 check_model,
                                 load_model,
                                 load_model_from_string,
                                 wheel_geom,
)
from beaconbot.sim.robot import Robot
from beaconbot.sim.rollout import Trajectory, rollout, set_contact_timeconst

__all__ = ["Support", "extract_params", "extract_support", "DEFAULT_SCENE", "Ids", "ModelError",
           "check_model", "load_model", "load_model_from_string", "wheel_geom", "Robot",
           "Trajectory", "rollout", "set_contact_timeconst"]
