"""The version of cobot-ik, in one place: `cobot_ik.__version__`, `cobot-ik --version`, the
cache folder of compiled programs (`core._program_files`) and the build (pyproject.toml) read
it here. A module that imports nothing, so that the lowest layer can read it."""

__version__ = "0.4.0"
"""The version (CHANGELOG.md lists what each brought); `cobot-ik --version` prints it."""
