"""Solution paths: how a model's response is computed.

`_simulate` (the adaptive diffrax path and `Trajectory`), `_split_solver` and
`_switched_solver` (the exponential solvers), `_discrete` (the exact sample-rate
discretisation of the linear model), `_modal` (modes and frequency response), `_rig`
(a single rod on a rig), `_stop` (the braking drive of a stop). Imports `_base` and
`_physics`.
"""
