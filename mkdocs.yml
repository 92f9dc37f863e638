site_name: varplan_pin
site_description: Direct variational path planning for redundant manipulators (Shukla et al. 2013) on Pinocchio and Coal
docs_dir: docs
strict: true

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - toc.follow

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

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
            show_if_no_docstring: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true

nav:
  - Home: index.md
  - Method: method.md
  - Scene files: scenes.md
  - Command line: cli.md
  - Looking at a plan: viz.md
  - Benchmarks:
      - Running the benchmarks: benchmarks.md
      - "MotionBenchMaker results (generated)": bench_mbm.md
      - "MotionBenchMaker, two OMPL checkers (generated)": bench_mbm_checkers.md
      - "MotionBenchMaker paths, checked independently (generated)": bench_independent.md
      - "Method I against Method II (generated)": compare.md
      - "NLP solvers from the same start (generated)": same_start.md
      - "This version against a base (generated)": bench_versus_base.md
      - "Repeated queries in one scene (generated)": bench_repeated.md
      - "Peak memory of a run (generated)": bench_memory.md
      - "Backends on MotionBenchMaker (generated)": bench_solvers.md
      - "Goal sets and free yaw (generated)": bench_regions.md
      - "Carry upright (generated)": bench_carry_upright.md
  - Errors and guarantees: errors.md
  - Known limits: limits.md
  - Extending: extending.md
  - API reference: api.md
