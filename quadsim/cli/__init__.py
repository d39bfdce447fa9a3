"""The command line: `quadsim run | montecarlo | compare | analyze | tune | sweep | export | gains |
table | warmup` (`quadsim --help`); every command is a thin layer over the library."""

from quadsim.cli.main import main

__all__ = ["main"]
