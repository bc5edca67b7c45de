"""The command line's parts: the specification strings (`_specs`), the simulate,
sweep and modes commands and their shared checks (`_commands`), the identify command
(`_identify_command`), the rod commands (`_rod_commands`) and the subcommands' arguments
(`_parser`). `jaxhex.cli` builds the parser and holds `main`. May import every layer.
"""
