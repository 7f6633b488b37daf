"""The arm and its closed form: the `Robot`, the SRS chain's equations, forward kinematics and
the analytic IK at one swivel angle, every joint in closed form in the swivel angle θ, and the
exact set of feasible swivel angles.

`status` (the status flags), `_checks` (the checks of user input at the boundary), `robot`,
`_srs` (every equation of the SRS chain once), `kinematics`, `rotations`, `analytic`,
`closed_form`, `_limit_roots` and `feasible`; public as `cobot_ik.robot`, `cobot_ik.status`, ...
"""
