"""The physics core: the hexapod as one differentiable vector field.

Rotations, the geometry of the joints and rods, the rigid platform, the fuzzy
membership functions and the rod stiffness laws, the rods and their variants
(`_rods`), the excitation, the sensors (`_observation`), the hexapod (`_model`), the
platform with dampers (`_damper`), the linearised `M, D, K` (`_linear`), and the
table of named parameters (`_parameters`). Imports only `_base`.
"""
