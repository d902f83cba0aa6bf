site_name: pasmap
site_description: People as sensors - imputing occluded map regions from the behaviour of other drivers.
docs_dir: docs
site_dir: site
strict: true
hooks:
  - mkdocs_hooks.py
validation:
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false

nav:
  - Home: index.md
  - Results:
      - results/index.md
      - Case 1, simulator: results/occupancy.md
      - Case 2, JAAD: results/landmarks.md
      - Case 1, DUT: results/dut.md
      - Driver sensor models: results/sensor_models.md
      - Online mapper: results/online.md
      - Speed: results/speed.md
  - Methods:
      - Evaluation protocols: protocols.md
      - Seeds: seeds.md
      - Driver evidence: driver_evidence.md
      - The simulator: simulator.md
      - Human-factors sources: human_factors.md
      - "Case 1: outputs": occupancy.md
      - "Case 2: method": landmarks.md
      - "Case 1 on DUT: method": dut.md
      - "Driver sensor models: method": sensor_models.md
      - Online mapping: online.md
      - Closed-loop driving: driving.md
  - Code:
      - Architecture: architecture.md
      - Development: development.md
      - API reference:
          - reference/index.md
          - Public API: reference/api.md
          - pasmap.online: reference/online.md
          - pasmap.sim: reference/sim.md
          - pasmap.metrics: reference/metrics.md
