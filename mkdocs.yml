site_name: atap
site_description: Task-oriented grasping with affordance-targeted active perception
docs_dir: docs
site_dir: site
theme:
  name: material
  features: [navigation.sections, content.code.copy]
exclude_docs: |
  results/*/
nav:
  - Home: index.md
  - Method: method.md
  - Architecture: architecture.md
  - Sensing: sensing.md
  - Speed: speed.md
  - Learned backends: learned_backends.md
  - ROS bags: ros.md
  - ManiSkill3 backend: maniskill.md
  - API reference: api.md
  - Results:
      - Index: results/README.md
      - History: results/history.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            members_order: source
            show_root_heading: true
markdown_extensions:
  - tables
  - admonition
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: info   # links to results folders (repository paths, not site pages)
  anchors: warn
