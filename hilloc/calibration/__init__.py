"""Calibration: lidar poses, noise bounds, clock offsets and v_max from recorded errors."""
