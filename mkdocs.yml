site_name: drake_metaloco
site_description: A SpotMicro quadruped that learns to walk with a learned-model MPC and adapts online through meta-learning, as Drake systems diagrams.
docs_dir: docs
site_dir: site
strict: true
# Pages as NAME.html, links to files: the built site/ reads opened from disk too (no
# directory listings); `mkdocs serve` serves it as well.
use_directory_urls: false
# Wide tables scroll sideways; included reports' headings sit below their section.
extra_css: [stylesheets/extra.css]
hooks: [docs/hooks/included_headings.py]
theme:
  name: material
  features: [navigation.sections, content.code.copy]
nav:
  - Home: index.md
  - Scenarios and perturbations: scenarios.md
  - Controllers: controllers.md
  - Training and recipes: training.md
  - Meta-learning: meta-learning.md
  - Three legs: three-legs.md
  - Sudden events: sudden-events.md
  - Results: results.md
  - Studies: studies.md
  - Building your own diagram: build-your-own-diagram.md
  - The design: design.md
  - The robot: robot.md
  - Benchmarks: benchmarks.md
  - Mutation testing: mutation-testing.md
  - API reference: api.md
# The study reports and plots are included from results/ (docs/results links to it), so a
# figure has one source: the report a study wrote.
exclude_docs: |
  hooks/
  results/**/*.csv
  results/**/*.json
  results/**/*.npz
  results/**/series/
  results/**/report.md
  results/**/before.md
  results/**/survivors.md
not_in_nav: |
  results/
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [".", "docs"]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            show_source: false
            docstring_style: google
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
