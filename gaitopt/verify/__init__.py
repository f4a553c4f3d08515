"""Verification: solver-independent checks, hybrid simulation, Poincaré analysis."""
