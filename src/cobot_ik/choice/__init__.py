"""Choosing the swivel angle θ: the best configuration over every branch and feasible swivel
angle by an objective, its implicit derivative, and swivel profiles θ(t) along a path.

`_objective_args` (objectives as arguments of jitted functions), `_search` (the search over θ),
`_implicit` (the derivative of the optimum), `swivel` (`solve`, `optimize_swivel`,
`swivel_grid`) and `profiles` (`optimize_profile`); public as `cobot_ik.swivel` and
`cobot_ik.profiles`. The objectives themselves are `cobot_ik.objectives`.
"""
