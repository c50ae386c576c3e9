"""The competition's arena: sizes that are rules of the festival, not of the robot.

Beacons are small lamps on thin posts; a touch is judged from the hull's footprint
(computed from the MJCF, `beaconbot.sim.world`) and these radii. ROBOT_START_RADIUS and
ROBOT_WIDTH bound the shipped robot for the scenario loader, which checks a file before
any model is compiled (the hull the referee uses is the model's own).
"""

from __future__ import annotations

#: Radius (m) of a beacon's post, used for every overlap check. The festival's beacons are
#: small emitters on thin posts; 5 cm is a generous bound.
BEACON_RADIUS = 0.05


#: Radius (m) of the circle around the axle midpoint that the robot's hull must fit in at
#: the start: no beacon may be within BEACON_RADIUS + ROBOT_START_RADIUS of the start.
ROBOT_START_RADIUS = 0.20


#: Width (m) of the robot across its wheels (the shipped model's hull is 0.23 m wide). A gate
#: is at least ROBOT_WIDTH + 2 * BEACON_RADIUS between the beacons' centres, or the robot
#: cannot pass without touching a post.
ROBOT_WIDTH = 0.24


MIN_GATE_WIDTH = ROBOT_WIDTH + 2 * BEACON_RADIUS


#: Side (m) of the largest field a scenario may describe: gates, slip patches and the like
#: must fit in it (the festival's field is a few metres; 20 m is a generous bound).
FIELD_SIZE = 20.0


LAMP_RADIUS = 0.04        # m


LAMP_HEIGHT = 0.17        # m above the floor: about the onboard camera's height


CONTACT_DISTANCE = 0.02     # m: hull-to-post gap that counts as a touch
