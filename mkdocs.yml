site_name: uavsim
site_description: Discrete-event simulation of UAV networks that borrow spectrum from a primary network in disaster relief
docs_dir: docs
strict: true
# The reference pages are generated from the code at every build (docs/_hooks.py).
hooks:
  - docs/_hooks.py
exclude_docs: |
  /_hooks.py
  /tutorials/out/
  /tutorials/my_strategies.py
  /benchmark/*.md
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - attr_list
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.highlight
  # --8<-- includes the tables uavsim benchmark writes (docs/guide/benchmark.md)
  - pymdownx.snippets:
      check_paths: true
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
plugins:
  - search
  - mkdocs-jupyter:
      # The tutorials are stored with their outputs (tests/docs/test_tutorials.py checks them against a fresh
      # run): executing them here would take longer than the whole build may.
      execute: false
      include: ["*.ipynb"]
      ignore: ["*.md", "*.py"]
      cache: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            # The docstrings are prose with Sphinx roles and ``#:`` comments on constants, no sections.
            docstring_style: sphinx
            extensions:
              - griffe_sphinx
              - docs/_hooks.py:SphinxRoles
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            show_symbol_type_heading: true
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
not_in_nav: |
  /measurements/
  /authors-comparison/
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - How-to:
      - Write a strategy plugin: howto/strategy-plugin.md
      - Run a dynamic disaster scenario: howto/dynamic-scenario.md
      - Compare modes from a script: howto/compare-from-script.md
      - Sweep on a Dask cluster: howto/sweep.md
      - Train an agent: howto/train-agent.md
      - Reproduce the paper: howto/reproduce-paper.md
      - Plot and animate: howto/plot-and-animate.md
  - Guide:
      - Commands: guide/commands.md
      - Outputs: guide/outputs.md
      - Scenarios: guide/scenarios.md
      - Modes: guide/modes.md
      - Reproducibility: guide/reproducibility.md
      - The authors' code: guide/authors-code.md
      - Architecture: guide/architecture.md
      - Training environments: guide/envs.md
      - Scale: guide/scale.md
      - Benchmark: guide/benchmark.md
  - Tutorials:
      - Compare the modes: tutorials/01-compare-the-modes.ipynb
      - Your own strategy plugin: tutorials/02-your-own-strategy-plugin.ipynb
      - A wildfire, animated: tutorials/03-wildfire-animated.ipynb
  - The model: model.md
  - Reference:
      - Scenario keys: reference/scenario-keys.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
      - Plugin API: reference/plugin-api.md
      - Environments API: reference/envs.md
  - Performance: performance.md
  - Changelog: changelog.md
