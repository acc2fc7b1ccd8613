name: voxray
display_name: voxray
# npe2 manifest: the entry point is pyproject.toml's [project.entry-points."napari.manifest"].
contributions:
  commands:
    - id: voxray.read
      title: Open with voxray
      python_name: voxray.napari._reader:get_reader
    - id: voxray.render_widget
      title: Render with voxray
      python_name: voxray.napari._dock:RenderWidget
  readers:
    - command: voxray.read
      filename_patterns: ["*.nii", "*.nii.gz", "*.mha", "*.mhd", "*.nrrd", "*.nhdr", "*.dcm"]
      accepts_directories: true
  widgets:
    - command: voxray.render_widget
      display_name: Render with voxray
