site_name: flexopt
site_description: Learned, constraint-aware body control for flexible surgical robots
docs_dir: docs
site_dir: build/site          # build/ is ignored by git
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/commands.py
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences

extra_javascript:
  - js/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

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
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            heading_level: 2
            show_submodules: false

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Robots and scenes: robots-and-scenes.md
  - Actuation: actuation.md
  - Pressures and gravity: pressures.md
  - Controllers: controllers.md
  - Writing a task or limit: tasks-and-limits.md
  - Architecture: architecture.md
  - Retraction: retraction.md
  - Command line: cli.md
  - Run files and figures: outputs.md
  - Recordings: recordings.md
  - Browser console: console.md
  - ROS 2: ros2.md
  - Benchmarks: benchmarks.md
  - Reproduction: reproduction.md
  - Reliability and tests: reliability.md
  - API reference:
      - flexopt: api/index.md
      - flexopt.robot: api/robot.md
      - flexopt.learning: api/learning.md
      - flexopt.control: api/control.md
      - flexopt.sim: api/sim.md
      - flexopt.ros: api/ros.md
      - flexopt.console: api/console.md
      - flexopt.errors: api/errors.md
      - flexopt.units: api/units.md
