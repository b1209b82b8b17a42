site_name: zdpin
site_description: Redundancy resolution of robot arms with zeroing-dynamics pseudoinverse solvers
docs_dir: docs
strict: true
exclude_docs: |
  scripts/__pycache__/
nav:
  - Home: index.md
  - User guide: guide.md
  - Theory: theory.md
  - Performance, change by change: performance.md
  - API reference:
      - Solvers: api/solvers.md
      - Control: api/control.md
      - Robot: api/robot.md
      - Paths: api/paths.md
      - Null space: api/nullspace.md
      - Preflight: api/preflight.md
      - Activations and noise: api/noise.md
      - Kernels: api/kernels.md
      - Diagnostics: api/diagnostics.md
      - Recording: api/recording.md
      - Scenarios: api/scenarios.md
      - Sweeps: api/sweep.md
      - Errors: api/errors.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - attr_list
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
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            docstring_options:
              warn_missing_types: false
              warn_unknown_params: false
