"""The `cobot-ik` command's parts (its entry point is `cobot_ik.cli`): the parser, files in and
out, robot files, and the work of each command.

`_help` (the help texts), `_parser` (`build_parser`), `_io` (poses and paths read and checked,
`InputError`), `_write` (outputs checked and written atomically), `_robot_file` (`--robot`: a
preset or a file), `_commands` (`solve`, `track`, `retime`, `view`, `cache`) and `_demo`
(`cobot-ik demo`). Input is read and checked before any JAX computation; each command imports
the library's modules it needs when it runs.
"""
