site_name: nftsm
site_description: Finite-time tracking control of a differential-drive robot (back-stepping + NFTSM + RBF), reproduced and tested.
docs_dir: docs
site_dir: site
strict: true
nav:
  - Quick start: index.md
  - Theory (equations and code): theory.md
  - Reading the paper (errata): paper-decisions.md
  - Does the paper's claim hold?: claims.md
  - MuJoCo validation: mujoco.md
  - Exports (MCAP / ROS 2): exports.md
  - Tune it live (app, notebooks, Foxglove): app.md
  - Performance: performance.md
  - Gallery: gallery.md
  - CLI reference: cli.md
  - Scenario file reference: scenario-reference.md
