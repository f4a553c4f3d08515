"""Plots and animations. The core never imports this package."""
