"""Active sensing (robot side): the receding-horizon D-optimal planner of (v, omega)
(`planner`) and its hook in the closed loop (`driver`, `[control] active`). Imports as
`onboard`.
"""
