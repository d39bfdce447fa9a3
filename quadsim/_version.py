"""quadsim's version: the one place (pyproject.toml reads it; quadsim.__version__ is it)."""

__version__ = "0.1.0"
