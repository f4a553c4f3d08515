"""Gait libraries: gaits, sweeps (continuation), the HDF5 format, interpolation."""
