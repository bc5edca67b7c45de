"""The command line's parts: the specification strings (`_specs`), the simulate,
sweep and modes commands and their shared checks (`_commands`), the identify command
(`_identify_command`) and the rod commands (`_rod_commands`). `jaxhex.cli` holds the
parser and `main`. May import every layer.
"""
