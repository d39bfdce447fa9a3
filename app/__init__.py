"""quadsim's browser tuning app (viser): a thin layer over the headless `quadsim` package."""
