# The documentation site: `make docs` builds it with --strict into site/ (CI runs it).
# Strict: a broken link or anchor, a page outside docs/ linked, or a public name documented in
# docs/reference/ without a docstring (docs/reference/hooks.py) fails the build.
site_name: biodream
site_description: Dreaming and planning in recurrent spiking networks (Capone & Paolucci), in PyTorch
repo_name: biodream
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The model: model.md
  - Glossary: glossary.md
  - Tutorials:
      - tutorials/index.md
      - 1. Train and inspect a run: tutorials/1-train-and-inspect.md
      - 2. Your own Gymnasium env: tutorials/2-your-own-env.md
      - 3. Your own dreaming variant: tutorials/3-your-own-variant.md
      - 4. A panel, its statistics, a confirmation: tutorials/4-panel-and-confirmation.md
      - 5. Export to NIR: tutorials/5-export-to-nir.md
  - Findings:
      - Dreaming and planning: findings/dreaming.md
      - The paper's claims: findings/paper.md
  - Results (full record): results.md
  - Performance: performance.md
  - API reference:
      - reference/index.md
      - Statistics (biodream.experiments.curve_stats): reference/stats.md
      - From Python (guide): api.md
  - More:
      - Interop (NIR, Gymnasium, TensorBoard): interop.md
      - Contracts (order of updates): CONTRACTS.md
      - Dreams that pay (protocol): dreams-that-pay.md

# the data folders behind results.md: only their figures are pages' material
exclude_docs: |
  results/**/*.csv
  results/**/*.json
  results/**/*.txt
  results/**/*.py
  results/**/*.npz
  results/**/*.lock
  results/**/*.pdf
  results/**/*.md
  results/**/DONE
  results/**/REUSED
  results/**/FROM_RUN
  reference/hooks.py
  **/__pycache__/

not_in_nav: |
  anchors/*.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

hooks:
  - docs/reference/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - footnotes
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: true
  - toc:
      permalink: true
      # GitHub's anchors, which results.md's links (and tools/results_toc.py) use
      slugify: !!python/object/apply:pymdownx.slugs.slugify
        kwds:
          case: lower

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            heading_level: 2
            filters: ["!^_"]
