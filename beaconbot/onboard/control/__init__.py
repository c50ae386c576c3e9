"""From a heading error to motor voltages (robot side): the steering law (36) and (16)
(`steering`), the wheel-speed PI loop with back-EMF feed-forward (`wheels`), the open-loop
motion of the estimate task (`motion`) and the stuck-wheel watch (`watchdog`), each with
its N-episode twin for the batch engine. Imports as `onboard`.
"""
