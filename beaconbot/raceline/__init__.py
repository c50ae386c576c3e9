"""Minimum-time motion of the robot under its physical limits: the racing line.

Pure geometry and arithmetic on numpy (bottom layer: it imports only `params`,
`geometry` and `config`), shared by the judges' minimum-time bound (`tasks`, on the true
layout) and the racing autopilot (`onboard.racing`, on the robot's estimates):

- `path`: paths of the axle midpoint O' as lines, arcs and turns in place, and the
  joining of two poses by turn - straight - turn with a radius of its own per turn;
- `profile`: the fastest speed along a path within `params.DriveLimits` (the outer
  wheel's top speed, traction for accelerating and braking, the friction shared with
  turning), with speed caps at points (a touch);
- `clearance`: the hull footprint swept along a path against the beacons' posts;
- `course`: the targets of a task as waypoints (a touch, a segment to cross) and the
  solver that finds the fastest path through them that keeps its clearances.

Frames: a common planar frame (m, rad; headings counter-clockwise from +x); the judges
use the world frame, the robot its odometry frame.
"""
