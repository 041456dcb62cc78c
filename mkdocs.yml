site_name: memetic-mj
site_description: Memetic learning, a genetic algorithm and eligibility-trace RL backing a truck with a trailer, on MuJoCo physics and a kinematic model
docs_dir: docs
use_directory_urls: false
strict: true
exclude_docs: |
  hooks.py
  _*.md

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Reproduce the paper: tutorials/reproduce.md
      - Write your own study: tutorials/own-study.md
      - Write your own learner: tutorials/own-learner.md
      - Write your own meme encoding: tutorials/own-encoding.md
      - Run on a Ray cluster: tutorials/ray.md
      - Plot and compare experiments: tutorials/plot-and-compare.md
      - The task from your own code (dm_env, Gymnasium): tutorials/own-code.md
      - Track runs in TensorBoard or MLflow: tutorials/tracking.md
  - Explanations:
      - The task and the paper's open points: explanations/task.md
      - The trials engine: explanations/engine.md
      - The kinematic model and its exact step: explanations/kinematic.md
      - The physics rig, its validation and cost: explanations/physics.md
      - Physics regimes and warm starts: explanations/regimes.md
      - Fleets that differ and talk imperfectly: explanations/fleets.md
      - The statistics behind the verdicts: explanations/statistics.md
      - Performance: explanations/performance.md
      - What the results say: explanations/findings.md
  - Results:
      - Overview: results/index.md
      - The paper, kinematic (100 runs): results/kinematic/CLAIMS.md
      - The paper, MuJoCo (10 runs): results/mujoco/CLAIMS.md
      - Kinematic beside MuJoCo: results/mujoco/COMPARISON.md
      - Ablation of the open points: results/ablation/ABLATION.md
      - Physics validation: results/validation/VALIDATION.md
      - Physics regimes: results/regimes/CLAIMS.md
      - Policies across regimes: results/transfer/TRANSFER.md
      - Fleets (kinematic): results/fleets/CLAIMS.md
      - Fleets on the rig: results/fleets_rig/CLAIMS.md
      - Meme encodings: results/encodings/CLAIMS.md
      - Meme encodings on the rig: results/encodings_rig/CLAIMS.md
      - Statistical size of the tests: results/stats/SIZE.md
      - Videos: results/videos.md
  - Reference:
      - Commands and failures: reference/commands.md
      - Command line (generated): reference/cli.md
      - Configuration keys (generated): reference/config.md
      - Configuration files: reference/configuration.md
      - Python API: reference/api.md
      - Regenerating results: reference/regenerating.md
      - Layout: reference/layout.md
  - Development: development.md
