"""What the camera sees: the arena with its beacons, at the stepped robot's state.

The physics steps `World.dynamics`, the scene without the beacons (they have no collision
and no joints, so the robot moves bit-identically; a 1000-beacon arena stepped with them
runs 10x slower for nothing). Lines of sight and the onboard picture need the beacons:
`Sight` holds an `MjData` of the whole arena (`World.model`) and `sync()` copies into it
the kinematic results of the stepped data -- the poses of the bodies, geoms, sites,
cameras and lights the two models share (the beacons come last, so these are the first
rows of each array). Copied, not recomputed from qpos: after `mj_step` those poses are
one substep behind the state, and a ray or a picture must see exactly what it saw when
the beacons were stepped with the robot. The beacons' own poses are computed once, and
again when they move (`move_beacons`, applied when the physics next steps).
"""

from __future__ import annotations

import mujoco
import numpy as np

from beaconbot.sim.world import World

#: pose arrays per kind of object, copied row for row (the shared objects come first)
_FIELDS = {"nbody": ("xpos", "xquat", "xmat", "xipos", "ximat"),
           "ngeom": ("geom_xpos", "geom_xmat"), "nsite": ("site_xpos", "site_xmat"),
           "ncam": ("cam_xpos", "cam_xmat"), "nlight": ("light_xpos", "light_xdir"),
           "nmocap": ("mocap_pos", "mocap_quat")}


class Sight:
    """The whole arena's MjData kept at the pose of `source` (an MjData of
    `world.dynamics`). Where the arena has no beacons the two models are one and `data`
    is `source` itself."""

    def __init__(self, world: World, source: mujoco.MjData):
        self.model, self.source = world.model, source
        self.own = world.dynamics is not None and world.dynamics is not world.model
        self._pending = None
        if not self.own:
            self.data = source
            return
        dyn = world.dynamics
        self.data = mujoco.MjData(world.model)
        # (arena rows, stepped rows) of every pose array: views made once (each field
        # access of an MjData builds a new one), valid for the two datas' lives
        self._copies = []
        for n, fs in _FIELDS.items():
            rows = getattr(dyn, n)
            self._copies += [(getattr(self.data, f)[:rows], getattr(source, f)[:rows])
                             for f in fs]
        mujoco.mj_kinematics(self.model, self.data)     # the beacons at their start
        mujoco.mj_camlight(self.model, self.data)
        self.sync()

    def sync(self) -> mujoco.MjData:
        """Copy the stepped robot's poses in; returns the arena's data."""
        if self.own:
            for dst, src in self._copies:
                np.copyto(dst, src)
            self.data.time = self.source.time
        return self.data

    def move_beacons(self, mocap: np.ndarray, xy: np.ndarray) -> None:
        """Moving beacons: their world positions (B, 2) m, by their mocap bodies, seen
        from the next `stepped()` on -- as when they were stepped with the robot: mj_step
        computes their poses from the mocap positions it starts with."""
        if not self.own:
            self.data.mocap_pos[mocap, :2] = xy
        else:
            self._pending = (mocap, np.array(xy, float))

    def stepped(self) -> None:
        """The physics is about to step: beacons moved since the last step take their
        new positions."""
        pending, self._pending = self._pending, None
        if pending is not None:
            self.data.mocap_pos[pending[0], :2] = pending[1]
            mujoco.mj_kinematics(self.model, self.data)   # the robot's rows: sync() again
