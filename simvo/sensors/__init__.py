"""Sensor models on ground truth (numpy only): Mid-Air ground-truth conventions, IMU, GPS, camera products."""
