site_name: flock
site_description: Teach an agent to flock among Reynolds boids, from expert datasets to online fine-tuning
docs_dir: docs
strict: true
exclude_docs: |
  hooks.py
  gen_results.py
hooks:
  - docs/hooks.py
extra_css:
  - stylesheets/extra.css
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - toc.follow
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            docstring_style: sphinx
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Results: results.md
  - Continuous actions: continuous.md
  - Fine-tuning: finetuning.md
  - Memory and radii: radii.md
  - DAgger: dagger.md
  - Many learners: many_learners.md
  - The reward: rewards.md
  - Seeds and sweeps: seeds_sweeps.md
  - Datasets: datasets.md
  - Performance: performance.md
  - Architecture: architecture.md
  - The rules: spec.md
  - CLI reference: cli.md
  - API:
      - Environments: api/envs.md
      - Rollouts and policies: api/rollout.md
      - Datasets: api/data.md
      - Learners: api/learn.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
