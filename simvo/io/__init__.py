"""Every reader and writer of a file format lives in this package (Mid-Air, KITTI, TUM, images).

Conventions are converted at this boundary and nowhere else.

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""
