"""Files and figures: records (`_records`, `_csv`, `_sidecar`), robot configurations
(`_config`, `_save_config`), the shipped examples (`_examples`), TOML (`_toml`),
atomic writes and output checks (`_io`), and the figures (`_plot`). Imports `_base`,
`_physics` and `_solution`.
"""
