site_name: contopt
site_description: Continuous control laws from unilateral constraints, beside the baselines people use
repo_url: https://github.com/contopt/contopt
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
  palette:
    - scheme: default
      primary: indigo
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
extra_javascript:
  - javascripts/mathjax.js
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [build/docs-tree]
          options:
            docstring_style: numpy
            extensions:
              - docs/griffe_sphinx_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            members_order: source
            merge_init_into_class: true
            show_if_no_docstring: false
            filters: ["!^_"]
nav:
  - Getting started: index.md
  - Tutorials:
      - Your own robot: tutorials/own-robot.md
      - Port a pink or mink controller: tutorials/port-pink.md
      - Compare laws with a report: tutorials/compare-laws.md
      - Verify your own operator: tutorials/verify-operator.md
  - Derivations and departures: derivations.md
  - API reference:
      - contopt: api/contopt.md
      - Solvers: api/solvers.md
      - Robots and tasks: api/robot.md
      - pink and mink adapters: api/interop.md
      - Simulation: api/sim.md
      - Verification: api/verification.md
