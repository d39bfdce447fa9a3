site_name: quadsim
site_description: A quadrotor control lab in the browser - simulator, controllers, analysis, tuning
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false  # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    scheme: default
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            heading_level: 2
markdown_extensions:
  - admonition
  - tables
  - attr_list
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
hooks:
  - scripts/docs_hooks.py
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The app: app.md
  - Tuning: tuning.md
  - Vehicles and worlds: vehicles-and-worlds.md
  - Controllers and trajectories: controllers-and-trajectories.md
  - Analysis: analysis.md
  - The firmware's controllers: firmware.md
  - Files and firmware parameters: files.md
  - Command line: cli.md
  - Examples: examples.md
  - The report's table: report.md
  - Performance: performance.md
  - Architecture: architecture.md
  - Design notes: internals.md
  - Extending: extending.md
  - API reference:
      - quadsim: api/quadsim.md
      - Simulation: api/simulation.md
      - Model: api/model.md
      - Analysis: api/analysis.md
      - Studies: api/studies.md
      - Files: api/files.md
      - Firmware: api/firmware.md
      - Runtime and extras: api/runtime.md
