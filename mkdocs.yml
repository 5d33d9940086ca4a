site_name: marl_aris
site_description: Multi-agent RL for aerial-RIS-assisted CoMP-NOMA networks
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
markdown_extensions:
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: false
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
exclude_docs: |
  training_curve.py
nav:
  - Home: index.md
  - Quick start: quickstart.md
  - Design: design.md
  - Layout of the code: layout.md
  - Environments: environments.md
  - Training: training.md
  - The marl_aris learner: learner.md
  - Baselines: baselines.md
  - Reproducing the paper:
      - Reproducing the paper: reproduce.md
      - Full run summary: reproduce/summary_full.md
  - Scale-out: scale.md
  - "Beyond the paper: CSI, moving users, layouts":
      - Imperfect CSI, moving users, layouts, robustness: beyond-paper.md
      - Robustness summary (quick): beyond/robustness_quick.md
      - Layouts summary (quick): beyond/layouts_quick.md
  - "Cities: urban blockage": urban.md
  - Sweeps: sweeps.md
  - Playback in rerun: playback.md
  - Use with other libraries: libraries.md
  - Performance: performance.md
  - GPU: gpu.md
  - What is guaranteed: guarantees.md
  - API reference:
      - Environments: api/envs.md
      - Library adapters: api/libraries.md
      - Simulator: api/sim.md
      - Physics: api/physics.md
      - Scenario: api/scenario.md
      - Task: api/task.md
      - Spec: api/spec.md
      - Algorithm: api/algo.md
      - Training: api/train.md
      - Configuration: api/config.md
      - Seeding: api/seeding.md
      - Baselines: api/baselines.md
      - Recording: api/record.md
      - Reproduction and sweeps: api/reproduce.md
      - Run folders: api/rundir.md
