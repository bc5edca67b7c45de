"""The rods: their parameters and formulas (`_rod`), the rod-model base and the
consistent modal rod (`_rod_models`, with the registry of variants by name), and one
module per further variant: `_static_correction`, `_printed`, `_bending`.

Importing this package registers every variant, so a configuration can name any of
them whichever module was imported first. `_band_reduced` (the consistent rod with its
modes above a cutoff condensed) takes its number of dynamic modes as an argument and is
not named by configurations: a simulation chooses it (`jaxhex.BandReduction`).
"""

from . import _bending as _bending
from . import _printed as _printed
from . import _static_correction as _static_correction
