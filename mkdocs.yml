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
nav:
  - Home: index.md
  - API reference:
      - quadsim: api/quadsim.md
