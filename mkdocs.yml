site_name: acslam-env
site_description: Multi-robot active collaborative SLAM (AC-SLAM) as a PettingZoo environment
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  gen_settings.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # The project's docstrings name parameters together ("a, b: ...") and leave
              # their types to the signature.
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2

validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - The env:
      - The environment: env.md
      - Settings: settings.md
      - Profiles: profiles.md
      - Maps: maps.md
      - SLAM and map merging: slam.md
  - Coordinators: coordinators.md
  - Evaluation: evaluation.md
  - Training: training.md
  - Results:
      - The paper's protocol: results/paper-protocol.md
      - RL coordinators: results/rl-coordinators.md
      - Speed: results/speed.md
      - "Calibration: ahmed2024": results/calibration.md
      - "Report: calibration, ahmed2024": results/calibration_ahmed2024/report.md
      - "Report: calibration, default": results/calibration_default/report.md
      - "Report: paper, ahmed2024": results/paper_ahmed2024/report.md
      - "Report: paper, default": results/paper_default/report.md
      - "Report: RL hand points, ahmed2024 (calibrated)": results/rl_hand_points_ahmed2024_calibrated/report.md
      - "Report: RL hand points, ahmed2024": results/rl_hand_points_ahmed2024/report.md
      - "Report: RL hand points, default (new defaults)": results/rl_hand_points_default_new_defaults/report.md
      - "Report: RL hand points, default": results/rl_hand_points_default/report.md
      - "Report: RL, 5 robots, ahmed2024 (calibrated)": results/rl_5_robots_ahmed2024_calibrated/report.md
      - "Report: RL, 5 robots, ahmed2024": results/rl_5_robots_ahmed2024/report.md
      - "Report: RL, open plan, ahmed2024 (calibrated)": results/rl_open_plan_ahmed2024_calibrated/report.md
      - "Report: RL, open plan, ahmed2024": results/rl_open_plan_ahmed2024/report.md
      - "Report: RL, open plan, default (new defaults)": results/rl_open_plan_default_new_defaults/report.md
      - "Report: RL, open plan, default": results/rl_open_plan_default/report.md
      - "Report: RL test grid, ahmed2024": results/rl_grid_ahmed2024/report.md
      - "Report: RL test grid, default": results/rl_grid_default/report.md
      - RL training runs: results/rl_training/README.md
  - Architecture: architecture.md
  - The paper's real system: reference/ahmed2024-real-system.md
  - API reference:
      - acslam_env: api/acslam_env.md
      - acslam_env.config: api/config.md
      - acslam_env.metrics: api/metrics.md
      - acslam_env.testing: api/testing.md
      - policies: api/policies.md
