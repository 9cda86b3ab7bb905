"""Offline design: observer gains, MPC prediction and gains, PID settings."""
