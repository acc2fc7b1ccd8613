# The user documentation (docs/*.md) and an API reference generated from the docstrings:
# `make docs` builds it into site/ with `mkdocs build --strict` (tests/test_docs.py builds it too).
site_name: voxray
site_description: Volume rendering of 3D images with a Rust core
docs_dir: docs
site_dir: site
strict: true
nav:
  - Home: index.md
  - API reference: api.md
  - Guides:
      - Label fields: labels.md
      - Several volumes: multi-volume.md
      - Scene files: scene-file.md
      - Presets and colour tables: presets-and-colortables.md
      - Exports: export.md
      - The viewer: viewer.md
      - napari: napari.md
      - GPU: gpu.md
      - Beyond one machine (Dask): distributed.md
      - Performance: performance.md
      - Gallery: gallery.md
  - VTK:
      - Comparison with VTK: vtk-comparison.md
      - VTK's multi-volume mapper: vtk-multivolume.md
theme:
  name: mkdocs
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [python]
          options:
            docstring_style: numpy
            # Layer's and render's drawing keywords are documented from one table (layer.py) and
            # reach them through **drawing, which griffe cannot match to a parameter by name.
            docstring_options:
              warn_unknown_params: false
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            # Imported, not parsed: render and Layer get their drawing keywords at import (layer.py).
            force_inspection: true
validation:
  # The docs link to files of the repository outside docs/ (ARCHITECTURE.md, bench/, examples/),
  # which read on GitHub but are not pages of the site.
  links:
    not_found: info
    unrecognized_links: info
    absolute_links: info
