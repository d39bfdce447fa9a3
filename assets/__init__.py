"""The quadrotor meshes (GLB) and their layout, installed as the package data of `quadsim_app.assets`.

This folder is the top-level `assets/` of the repository; pyproject.toml maps it to the package
`quadsim_app.assets`, so `importlib.resources.files("quadsim_app.assets")` finds the files in an editable install,
a wheel or a pipx install alike. `make_quadrotor_mesh.py` regenerates them."""
