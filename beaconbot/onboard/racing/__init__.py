"""The racing autopilot (robot side): the task at the robot's physical limits.

From the robot's own estimates only (the paper's sensors: bearings at the camera's rate,
the wheel encoders), `autopilot.Racer` plans the fastest path through the next targets
(`raceline`: turns and straights at the speed the limits allow, the hull kept clear of
every post it must not touch, margins that shrink as the estimates firm up), re-plans it
as each camera frame arrives, and follows it (`follow`) through the wheel-speed loop
with the commanded acceleration's torque fed forward (`wheels`). `course` holds each
task's goals and what the robot believes of them (touched, passed, the stage), `look`
what it does while a target is unknown: a turn that keeps its hull off the posts it
knows and brings new ones into view.
"""
