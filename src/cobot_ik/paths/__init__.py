"""Paths and tracking: the paths a tool follows, the paper's Jacobian method that tracks them
step by step, and the fastest timing of a joint path within the joint limits.

`trajectory` (the motion law, the path protocol and the path classes), `integrators`, `_dls`
(the tracker's law, one step), `_scan` (the loop over the steps), `tracking` (`track`),
`_reachability` and `retiming` (`retime`: TOPP-RA in closed form); public as
`cobot_ik.trajectory`, `cobot_ik.integrators`, `cobot_ik.tracking` and `cobot_ik.retiming`.
"""
