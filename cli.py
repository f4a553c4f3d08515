#!/usr/bin/env python3
"""Thin shim: ``python cli.py ...`` is the same as the ``gaitopt`` console script."""

import sys

from gaitopt.cli import main

if __name__ == "__main__":
    sys.exit(main())
