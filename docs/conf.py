"""Sphinx configuration of the pneumatic_arc docs: Markdown pages (MyST), built by ``make docs``
with warnings as errors, so a missing page or a broken cross-reference fails the build."""

project = 'pneumatic_arc'
author = 'pneumatic_arc developers'
copyright = '%Y, pneumatic_arc developers'
extensions = ['myst_parser', 'sphinxcontrib.mermaid']
source_suffix = {'.md': 'markdown'}
root_doc = 'index'
exclude_patterns = ['_build']
myst_fence_as_directive = ['mermaid']  # ```mermaid blocks: GitHub draws them, and so does the HTML build
myst_heading_anchors = 3  # [text](page.md#a-heading) links resolve, and a missing anchor is a warning
html_theme = 'alabaster'
html_theme_options = {'description': 'Adaptive robust pressure control with a Kalman filter, on ROS 2',
                      'page_width': '1180px', 'sidebar_width': '230px'}
html_static_path: list[str] = []
nitpicky = True
