# Documentation site: `pip install -e ".[docs]" && mkdocs build --strict -d /tmp/site`
# (tests/test_docs_site.py builds it the same way and checks the API reference).
site_name: hmas
site_description: >-
  Heterogeneous multi-agent systems that sense each other by bearings: rigidity, formation
  control, localization, tilting-quadrotor NMPC and bearing-based landing.
docs_dir: docs
site_dir: build/site   # ignored by git (build/); CI passes -d
strict: true
use_directory_urls: true
exclude_docs: |
  hooks/
  bench/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - search.suggest

hooks:
  - docs/hooks/bench_table.py
  - docs/hooks/known_docstring_issues.py

validation:
  # a page not in the nav does not fail the build (pages may be in progress);
  # tests/test_docs_site.py::test_nav_lists_every_page fails and names it
  omitted_files: info
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            show_submodules: false
            heading_level: 2

nav:
  - Getting started: index.md
  - Tutorials:
      - Your own team in ten lines: tutorials/own_team.md
      - Localize a target from three bearings: tutorials/localize.md
      - Land with your own controller: tutorials/landing.md
      - Run a campaign on a Dask cluster: tutorials/dask_campaign.md
      - Fly the bridge against PX4: tutorials/px4_bridge.md
  - Thesis chapters:
      - "Ch. 2: bearing rigidity": rigidity.md
      - "Ch. 2: formation control": formation.md
      - "Ch. 3: localization": localization.md
      - "Ch. 4: tilting quadrotor": tilting.md
      - "Ch. 5: landing": landing.md
      - Errata: errata.md
  - Beyond the thesis:
      - Mixed sensing rigidity: rigidity_mixed.md
      - Localization beyond ch. 3: localization_beyond.md
      - Landing outdoors: landing_outdoor.md
      - NMPC backends: nmpc.md
      - Monte Carlo campaigns: campaigns.md
      - PX4, RotorPy, MCAP: interop.md
      - Gymnasium and PettingZoo: envs.md
      - MuJoCo cross-check: mujoco.md
      - Reliability: reliability.md
      - Performance: performance.md
  - Benchmarks: bench.md
  - API reference:
      - api/index.md
      - hmas.geometry: api/geometry.md
      - hmas.rigidity: api/rigidity.md
      - hmas.models: api/models.md
      - hmas.sensing: api/sensing.md
      - hmas.estimation: api/estimation.md
      - hmas.control: api/control.md
      - hmas.sim: api/sim.md
      - hmas.sim.systems: api/sim_systems.md
      - hmas.campaign: api/campaign.md
      - hmas.interop: api/interop.md
      - hmas.envs: api/envs.md
      - hmas.scenarios: api/scenarios.md
      - hmas.report: api/report.md
      - hmas.errors: api/errors.md
