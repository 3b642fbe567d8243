"""Signals around the loop: an external wrench on the platform, and sensors between plant and controller."""
