"""quadsim's browser tuning app (viser): a thin layer over the headless `quadsim` package.

`quadsim-app [--host 127.0.0.1] [--port 8080] [--exports DIR]` (or `python -m quadsim_app`); needs the
`app` extra (`pip install 'quadsim[app]'`)."""
