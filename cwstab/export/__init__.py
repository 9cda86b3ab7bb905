"""Exports for the microcontroller: C header of gains, C controller, design JSON."""
