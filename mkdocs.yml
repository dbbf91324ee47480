# The documentation site: `python -m pip install -e ".[docs]" && mkdocs build --strict` (or `mkdocs serve`).
# Offline: no theme fonts, no inventories; the API reference is read from the sources (griffe, static).
site_name: daejnea
site_description: Dynamics and control of dual-arm robots with elastic joints (the DA-EJNEA)
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

nav:
  - Home: index.md
  - The command line: command-line.md
  - Your robot: your-robot.md
  - Plans within the limits: limits.md
  - A grasp held by friction: friction-grasp.md
  - Results:
      - The paper's experiment: results.md
      - The loop as a real robot sees it: loop.md
      - Robustness (sweep): sweep.md
      - Control under model error: model-error.md
      - Why fl degrades under model error: robustness.md
      - Holding the object (internal force, passivity, a push): passivity.md
      - Holding the object, a study: holding.md
      - Identification: identification.md
      - Friction, a study: friction.md
  - The paper:
      - How the equations are made exact: exact.md
      - Notes on the paper: paper-notes.md
  - Validation: validation.md
  - Benchmark: benchmark.md
  - Development: development.md
  - API reference:
      - daejnea: api/daejnea.md
      - core: api/core.md
      - config: api/config.md
      - robots: api/robots.md
      - system: api/system.md
      - dynamics: api/dynamics.md
      - planning: api/planning.md
      - control: api/control.md
      - sim: api/sim.md
      - identification: api/identification.md
      - study: api/study.md
      - viz: api/viz.md

exclude_docs: |
  griffe_roles.py

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - autorefs:
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            filters: ["!^_"]
            members_order: source
            heading_level: 2
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            show_if_no_docstring: false
            show_symbol_type_heading: true
