"""Every reader and writer of a file format lives in this package (Mid-Air, KITTI, TUM, images).

Conventions are converted at this boundary and nowhere else.
"""
