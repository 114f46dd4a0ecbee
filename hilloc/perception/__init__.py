"""Perception: lidar scans to marker detections (pure)."""
