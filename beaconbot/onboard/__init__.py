"""The robot's computer (robot side): everything that turns what the robot senses into
what it does -- odometry, estimation, tracking, planning, guidance, control, active
sensing, composed by `autopilot.Autopilot` (`act(observation) -> action`). It sees no
ground truth: it may import `sensors` (the observation types), `geometry`, `config`,
`params` and `errors`, and never the world side (`sim`, `tasks`, `faults`, `episode`),
MuJoCo or dm_control -- `tests/test_layers.py` checks it.
"""
