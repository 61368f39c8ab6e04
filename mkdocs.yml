site_name: engsim
site_description: Engine mounting systems — rigid bodies on elastic mounts, cross-validated by MuJoCo
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false
theme:
  name: material
  font: false
  features:
    - content.code.copy
    - navigation.sections
nav:
  - Home: index.md
  - Getting started:
      - The command line: cli.md
      - Input files and conventions: input.md
      - The legacy format and the thesis: legacy.md
      - The guided run: interactive.md
  - Tasks:
      - Verification with MuJoCo: verify.md
      - Operating points and transients: operating-points.md
      - Forced response and dynamic mounts: forced-response.md
      - Engine excitation and the Campbell diagram: excitation.md
      - The engine in the vehicle: vehicle.md
      - Design studies and Dask: studies.md
      - Sensitivities and optimization: optimization.md
      - Calibration: calibration.md
      - Pictures, videos and reports: reports.md
      - The web app: serve.md
      - The Python API: python-api.md
  - Reference:
      - JSON outputs and their schemas: json.md
      - Compatibility: compatibility.md
      - Architecture: architecture.md
      - Design notes: design-notes.md
      - API reference: reference/index.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.highlight
  - toc:
      permalink: true
