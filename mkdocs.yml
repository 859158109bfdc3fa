# The documentation site: `pip install -e '.[docs]'`, then `mkdocs serve` (or `mkdocs build --strict`,
# which tests/test_docs.py runs in the suite). Material theme; the API reference is generated from
# the docstrings by mkdocstrings, the CLI reference from the commands' own help by mkdocs-click, and
# the tutorials are the jupytext notebooks in examples/, executed while the site is built.
site_name: gaitcycle
site_description: Find, continue and analyse the walking limit cycles of hybrid mechanical systems
site_url: https://gaitcycle.example.org/
repo_url: https://github.com/gaitcycle/gaitcycle
repo_name: gaitcycle/gaitcycle
edit_uri: ""
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

hooks:
  - docs/hooks/gaitcycle_docs.py

# the hook and the figures' generator data are not pages
exclude_docs: |
  hooks/
  figures/*.json

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - mkdocs-click

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: true
            heading_level: 2
  - mkdocs-jupyter:
      include: ["tutorials/tour_*.ipynb"]  # examples/tour_*.py, staged by the hook
      execute: true
      allow_errors: false
      include_source: true
      ignore_h1_titles: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Tutorials:
      - The simplest walker, end to end: tutorials/tour_simplest.ipynb
      - The compass gait and the papers: tutorials/tour_papers.ipynb
      - A walker of your own: tutorials/tour_own_walker.ipynb
  - How-to:
      - Bring your own walker: own-walker.md
      - Bring your own walker (reference): user_walker.md
      - Gaits with several domains: domains.md
      - Continuation and bifurcations: continuation.md
      - Basins at scale: basins.md
      - Sensitivities: sensitivity.md
      - Design by gradients: design.md
      - Proofs of gaits: proofs.md
  - Models:
      - Simplest walker: simplest.md
      - Compass gait: compass.md
      - Powered simplest walker: powered.md
      - Kneed walker: kneed.md
      - SLIP runner: slip.md
  - Papers:
      - Makarenkov (Melnikov): melnikov.md
      - Freidovich et al. (VHC): vhc.md
      - Fridman et al. (torso biped): torso3.md
  - Reference:
      - Python API: api/index.md
      - Models and registry: api/models.md
      - Maps, hybrid systems, integrators: api/engine.md
      - Families (continuation, basins): api/families.md
      - Mechanics (energies): api/mechanics.md
      - Files (gaitcycle.io): api/io.md
      - Command line: cli.md
  - Benchmarks: benchmarks.md
  - Changelog: changelog.md
