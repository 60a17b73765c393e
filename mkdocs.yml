site_name: nftsm
site_description: Finite-time tracking control of a differential-drive robot (back-stepping + NFTSM + RBF), reproduced and tested.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  /_ext/
validation:
  anchors: warn
theme:
  name: material
  font: false           # system fonts: nothing is fetched from Google Fonts, at build or view time
  features:
    - navigation.sections
    - navigation.top
    - search.suggest
    - search.highlight
    - content.code.copy
plugins:
  - search
  - mkdocs-jupyter:
      execute: false           # tests/test_notebooks.py executes them; the site shows them as committed
      include_requirejs: false # nothing fetched from a CDN
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/_ext/rest_to_markdown.py:RestToMarkdown
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary: true
markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
nav:
  - Quick start: index.md
  - Architecture: architecture.md
  - Theory (equations and code): theory.md
  - Reading the paper (errata): paper-decisions.md
  - Does the paper's claim hold?: claims.md
  - Kinematic trackers (pure pursuit, RPP, LQR): trackers.md
  - The league (tuned laws, held-out conditions): league.md
  - What a robot measures (sensing): sensing.md
  - MuJoCo validation: mujoco.md
  - Exports (MCAP / ROS 2): exports.md
  - On a ROS 2 robot (DDS): ros2.md
  - The controller in C (robots, microcontrollers): embedded.md
  - Tune it live (app, notebooks, Foxglove): app.md
  - Notebooks:
      - A paper figure: notebooks/paper-figure.ipynb
      - Tune two gains: notebooks/tune-gains.ipynb
      - A small Monte Carlo: notebooks/monte-carlo.ipynb
  - Performance: performance.md
  - Design notes: design-notes.md
  - Gallery: gallery.md
  - CLI reference: cli.md
  - Scenario file reference: scenario-reference.md
  - Trust boundary and robustness: trust.md
  - API reference:
      - api/index.md
      - Top level: api/top-level.md
      - Scenario: api/scenario.md
      - Dynamics: api/dynamics.md
      - Sensing: api/sensing.md
      - Control: api/control.md
      - Compile infrastructure: api/jit.md
      - Kernel: api/kernel.md
      - Simulation: api/simulation.md
      - Studies: api/studies.md
      - Outputs: api/outputs.md
      - Embedded: api/embedded.md
      - ROS 2: api/ros2.md
      - App: api/app.md
      - Command line: api/cli.md
