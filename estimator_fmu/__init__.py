"""Fourier-series EKF, phase estimation and step synchronizer for HeartLander: plain numpy."""
