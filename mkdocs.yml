# The docs/ pages as a site: `mkdocs build --strict` (scripts/test.sh builds it into a temporary
# folder, so a broken link or a page missing from the nav fails the test command)
site_name: nsmc
site_description: Tracking control of robot manipulators with second-order neuro-sliding mode, on exact Pinocchio dynamics
docs_dir: docs
theme:
  name: mkdocs
markdown_extensions:
  - tables
  - toc:
      permalink: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - The method: method.md
  - The paper's experiment: paper.md
  - Robots: robots.md
  - Head to head: head-to-head.md
  - Tuning: tune.md
  - Sweeps: sweeps.md
  - Speed: speed.md
  - Bench table: bench.md
  - Viewer: viewer.md
  - Driving a robot: hardware.md
  - Hardening: hardening.md
  - Experiment files: experiment-files.md
  - Developer: developer.md
