"""Many beacons from anonymous bearings (robot side): the multi-beacon tracker in Stone
Soup's roles (`tracker` composes `hypothesiser`, `associator`, `updater`, `deleter`,
`initiator`), the binding of its tracks to the course card's beacons (`binding`: free
slots, card matching, the snake's gates), and the estimator that hands them to the planner
(`estimator`). Imports as `onboard`.
"""
