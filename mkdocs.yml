# The simgen documentation: `mkdocs build --strict` (tests/test_docs.py runs it) turns every
# warning into an error, and the validation below makes a broken link or anchor a warning.
site_name: simgen
site_description: Multi-drone harbour datasets on MuJoCo, and the GNN trainer that consumes them
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    scheme: default
    primary: blue grey
    accent: indigo

hooks:
  - scripts/docs_hooks.py  # links from a page to repository files outside docs/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

nav:
  - Overview: index.md
  - Install: install.md
  - Data:
      - Generate: generate.md
      - Scale out: scale.md
      - Look and weather: look.md
      - Lenses: lens.md
      - Instances and COCO: instances.md
      - Corrupt: corrupt.md
      - Tools: tools.md
      - Reliability: reliability.md
      - Data contract: schema.md
  - Learning:
      - Train: train.md
      - Reproducing the paper: paper.md
  - Reference:
      - Command line: cli.md
      - Performance: performance.md
      - Architecture: architecture.md
      - Determinism: determinism.md
  - Notes:
      - The Mesa shader leak: notes/mesa-leak.md
      - "Ties in Filament's draw order": notes/renderer-race.md
      - Seams in the ground: notes/seams.md
