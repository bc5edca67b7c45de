"""Identification: free parameters and residuals (`_problem`), Levenberg–Marquardt
(`_least_squares`), starts (`_starts`, `_breakpoints`), checks of a fit (`_reach`,
`_assessment`, `_tolerance`), outcomes and results (`_outcome`, `_result`), the
strategy (`_identify`), ensembles (`_ensemble`), profiles (`_profile`), the rod test
(`_rodtest`), experiment design (`_design`, `_design_check`) and static stiffness
tests (`_static_test`). Imports every layer below the command line except `_sweeps`.
"""
