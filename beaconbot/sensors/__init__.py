"""What the robot can sense, and what crosses between the world and the robot: the camera
as a sensor (`camera`: frames, noise, field of view, latency, dropouts, outliers,
clutter, with hooks for line of sight and pixel detection) and the observation, action
and telemetry types (`observation`). Pure: no MuJoCo; may import `geometry`, `config`,
`params`, `errors`.
"""
