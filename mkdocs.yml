# The ucat-twin documentation: MkDocs with the Material theme, built offline and with warnings as
# errors (`mkdocs build --strict`; tests/test_docs.py builds it). Why MkDocs: the pages are Markdown
# like the README; one small hook (docs/hooks.py) includes the generated result files of renders/ as
# they are and writes the scenario format, the parameter sets and the layer pages from the code;
# mkdocstrings renders the API reference from the docstrings.
site_name: ucat-twin
site_description: A MuJoCo digital twin of the U-CAT four-fin underwater robot with fault-tolerant control allocation
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks.py
  __pycache__/
strict: true
validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

theme:
  name: material
  font: false          # no web fonts: the site is built and read without a network
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy

extra_css:
  - stylesheets/extra.css

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            show_signature_annotations: false
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:     # --8<-- "renders/x.md" also includes a file (base path: the repository)
      check_paths: true

# Pages that other parts of the project add go where the comments say.
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenarios: scenarios.md
  - The model: model.md
  - The camera: camera.md
  - The robot: robot.md
  - Fault kinds: faults.md
  - Controller: controller.md
  - Python API: python-api.md
  - Tuning: tuning.md
  - Results against the paper: results.md
  - Diagnostics: diagnostics.md
  - State estimator and camera: estimator.md
  - Campaigns: campaigns.md
  - Reliability: reliability.md
  - Engine: engine.md
  - Start-up: startup.md
  - Benchmark: benchmark.md
  - Gymnasium environments: gym.md
  - Render cost: render-cost.md
  - Architecture:
      - architecture/index.md
      - core: architecture/core.md
      - plant: architecture/plant.md
      - control: architecture/control.md
      - sim: architecture/sim.md
      - viz: architecture/viz.md
      - report: architecture/report.md
      - campaign: architecture/campaign.md
      - envs: architecture/envs.md
      - app: architecture/app.md
  - Paper to code: paper-map.md
  - API reference:
      - api/index.md
      - core: api/core.md
      - plant: api/plant.md
      - control: api/control.md
      - sim: api/sim.md
      - viz: api/viz.md
      - report: api/report.md
      - campaign: api/campaign.md
      - envs: api/envs.md
      - app: api/app.md
