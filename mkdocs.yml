# ballplate's documentation: `make docs` (the two commands of docs/index.md's "Building these pages")
site_name: ballplate
site_description: Model, design, simulate, validate and operate a ball-balancing platform in Python
repo_url: ""
docs_dir: docs
site_dir: build/site
strict: true
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/ballplate_docs.py
theme:
  name: material
  font: false          # no Google Fonts: the site builds and reads offline (no CDN)
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true    # a snippet whose file or section is gone fails the build
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/_hooks/griffe_rst.py:RstRoles
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The mechanism and its models: concepts/mechanism.md
      - Plants, and which to use: concepts/plants.md
      - Controllers: concepts/controllers.md
  - How-to:
      - Your own platform's parameters: how-to/parameters.md
      - A hobby rig with RC servos: how-to/servo.md
      - A three-arm plate (Project Moab): how-to/three-arm.md
      - A scenario of your own: how-to/scenario.md
      - Identify your motor from a CSV: how-to/identify.md
      - Tune the gains: how-to/tune.md
      - A robustness sweep on Dask: how-to/sweep.md
      - Export to a board and run HIL: how-to/export-hil.md
      - Train a policy: how-to/train.md
      - A camera rig, calibration, an estimator: how-to/camera.md
  - Tutorials (notebooks): tutorials.md
  - Gallery: gallery.md
  - Reference:
      - Command line: reference/cli.md
      - Scenario files: reference/scenarios.md
      - Python API: reference/api.md
  - Changelog: changelog.md
