site_name: jaxfinger
site_description: Differentiable simulation, disturbance-observer sliding-mode control and swarm tuning of tendon-driven robot fingers, in JAX.
docs_dir: docs
site_dir: site
strict: true

hooks:
  - docs/hooks.py  # the figure marks of docs/render_pages.py are removed before rendering

extra_css:
  - stylesheets/extra.css

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            # fields and constants documented by a comment (`q: jax.Array  # (N, n) rad`)
            # show that comment
            extensions:
              - docs/griffe_comments.py
            docstring_style: google
            docstring_options:
              # `Args:` entries carry shapes and units in prose, not types; several
              # entries document two parameters at once (`f_min, f_max: ...`)
              warn_missing_types: false
              warn_unknown_params: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_submodules: false
            show_if_no_docstring: true
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false

exclude_docs: |
  render_readme.py
  *.py

nav:
  - Home: index.md
  - Guides:
      - The model and its defaults: model.md
      - Corrections to the paper: paper_corrections.md
      - Controllers and your own: controllers.md
      - Tuning: tuning.md
      - System identification: identification.md
      - Sweeps and sensitivities: sweeps.md
      - The tendon finger: tendons.md
      - "Control analysis: margins, MuJoCo": control.md
      - Command line: cli.md
      - Scaling out: scaling.md
      - Performance: performance.md
      - Reproducing the paper: reproduce.md
      - Design: design.md
      - Development: development.md
  - Studies:
      - studies/index.md
      - "The tendon finger": studies/tendons.md
      - "The paper's experiments": studies/paper_results.md
      - "Sweeps": studies/sweeps.md
      - "Performance": studies/performance.md
      - "Identification": studies/identification.md
      - "Tuning": studies/tuning.md
      - "Per-joint gains": studies/per_joint.md
  - Committed runs:
      - "Finger: the paper's claims": results/claims.md
      - "Finger: tables": results/tables.md
      - "Tendon finger: the paper's claims": results_tendon/claims.md
      - "Tendon finger: tables": results_tendon/tables.md
  - Notebooks:
      - jaxfinger quick start: notebooks/00_quickstart.ipynb
      - PSO tuning of the controller gains: notebooks/01_pso_tuning.ipynb
      - Gradient refinement through the rollout: notebooks/02_gradient_refinement.ipynb
      - "Parameter sweeps, stability maps and sensitivities": notebooks/03_sweeps.ipynb
      - "System identification: identify, tune, validate": notebooks/04_identification.ipynb
  - API reference:
      - api/index.md
      - jaxfinger.dynamics: api/dynamics.md
      - jaxfinger.controllers: api/controllers.md
      - jaxfinger.sim: api/sim.md
      - jaxfinger.optim: api/optim.md
      - jaxfinger.identify: api/identify.md
      - jaxfinger.scale: api/scale.md
      - jaxfinger.io: api/io.md
      - jaxfinger.plotting: api/plotting.md
      - jaxfinger.paper: api/paper.md
      - jaxfinger.cli: api/cli.md
      - jaxfinger.runtime: api/runtime.md
