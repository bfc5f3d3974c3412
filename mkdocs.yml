site_name: camgeo + dac_models
site_description: Camera geometry for every lens (camgeo) and Depth Any Camera metric depth (dac_models)
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # annotations are optional in this code base; unknown parameter names stay errors
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
            heading_level: 3

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn

nav:
  - Home: index.md
  - Conventions: conventions.md
  - Camera models:
      - Pinhole and equirectangular: models/pinhole_erp.md
      - OpenCV: models/opencv.md
      - Division: models/division.md
      - Fisheye models: models/fisheye.md
      - Unified / omnidirectional: models/unified.md
  - Geometry:
      - ERP patches: geometry/erp.md
      - Warping: geometry/warp.md
      - Depth: geometry/depth.md
      - Batched and differentiable cameras: geometry/batched.md
      - Calibration boards and detection: geometry/boards.md
      - Calibration from board photos: geometry/calibration.md
      - Gravity from straight lines: geometry/gravity.md
      - Self-calibration and image circles: geometry/self_calibration.md
  - "Testing your camera model or plugin": testing.md
  - Camera files: io.md
  - Command line: cli.md
  - Depth Any Camera:
      - Overview: dac/index.md
      - Models: dac/models.md
      - Plugins: dac/plugins.md
      - Data: dac/data.md
      - Training: dac/training.md
      - Inference: dac/inference.md
      - Video and streams: dac/video.md
      - "Robot recordings: ROS bags and MCAP": dac/recordings.md
      - "Web demo": dac/web.md
      - "Deploy anywhere: ONNX": dac/deploy.md
      - Evaluation: dac/evaluation.md
      - "Generalisation: texture scale and unseen scenes": dac/generalisation.md
      - "Weights: names, download": dac/weights.md
      - Official weights: dac/official_weights.md
      - Demo: dac/demo.md
      - Default model: dac/default_model.md
      - Outdoor model: dac/outdoor_model.md
      - "Experiment: DAC vs baseline": dac/experiment.md
  - Benchmarks: benchmarks.md
  - Contributing: contributing.md
  - API reference:
      - camgeo: api/camgeo.md
      - dac_models: api/dac_models.md
