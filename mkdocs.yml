site_name: robotprint
site_description: Simulate and inverse-design electrified free-form robotic 3D printing
copyright: Copyright &copy; 2026 robotprint developers (MIT licence)
docs_dir: docs
strict: true
validation:
  anchors: warn  # a link to a heading that is not there fails the strict build too
hooks:
  - tools/mkdocs_hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - tools/griffe_rst_roles.py:RstRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Examples: examples.md
  - User guide:
      - Scenario fields: scenario.md
      - The model: physics.md
      - Time stepping: schemes.md
      - Free fall in closed form: freefall.md
      - Inverse design: design.md
      - Designing the bed: bed-design.md
      - Scale (executors, Dask, SLURM): scale.md
      - Fault tolerance: tolerance.md
  - The course text:
      - Errata and readings: errata.md
      - References: references.md
  - Reference:
      - robotprint (top level): api/robotprint.md
      - Scenario: api/scenario.md
      - Results and the forward model: api/results.md
      - Submodels and schemes: api/physics.md
      - Inverse design: api/design.md
      - Executors: api/parallel.md
      - Files in and out: api/io.md
      - Figures: api/plots.md
      - Many-body printing: api/manybody.md
  - Project:
      - Platform notes: platform.md
      - Benchmarks: benchmarks.md
      - Dependencies: dependencies.md
