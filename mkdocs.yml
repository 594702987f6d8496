site_name: cosim
site_description: Robust minimax input shapers for flexible machines modelled as FMUs
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false

validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The design spec: spec.md
  - Commands: commands.md
  - Bringing your own plant: own-plant.md
  - Controllers: controllers.md
  - Export to a machine controller: export.md
  - Python API: python.md
  - API reference: reference.md
  - Reliability and limits: reliability.md
  - Benchmarks: benchmarks.md
  - Package layout: layout.md
