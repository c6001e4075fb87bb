"""Calibration: estimating a person's profile from recorded calibration data."""
