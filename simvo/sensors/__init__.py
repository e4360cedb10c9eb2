"""Sensor models on ground truth (numpy only): Mid-Air ground-truth conventions, IMU, GPS, camera products.

Layer 1 of the package (README "Layout"): imports only its own layer and the foundation (geometry,
trajectory, errors, config, resources, rates); `tests/test_layers.py` checks it.
"""
