site_name: jaxhex
site_description: A hexapod on elastic rods as a differentiable ODE in JAX — simulation, modal analysis, identification and fuzzy sweeps.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_bases: true
            members_order: source
            separate_signature: true
            show_signature_annotations: false
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 3

not_in_nav: |
  /figures/**

nav:
  - Home: index.md
  - Python use: guide.md
  - The command line: cli.md
  - Performance and solver choice: performance.md
  - Workflows:
      - Simulate: workflows/simulate.md
      - Identify from arrays: workflows/identify.md
      - Fuzzy sweep: workflows/sweep.md
      - Modes and state space: workflows/modal.md
  - The model: model.md
  - Parameters: parameters.md
  - Files: files.md
  - Records: records.md
  - Measured modes: modal.md
  - "Paper 001: the rotations bound": rotations.md
  - Beyond one machine: cluster.md
  - Architecture: architecture.md
  - API reference:
      - Model: api/model.md
      - Excitations: api/excitation.md
      - Simulation: api/simulation.md
      - Linear analysis: api/linear.md
      - Records and identification: api/identification.md
      - Fuzzy numbers and sweeps: api/fuzzy.md
      - Configurations and files: api/files.md
