"""gaitopt: symbolic hybrid dynamics, HZD gait optimisation and verification for bipeds and
human-exoskeleton systems.

The public entry points of the model layer::

    from gaitopt.model import load_model
    model = load_model("configs/models/rabbit.yaml")
    M = model.mass_matrix(q)            # casadi.Function, named inputs/outputs
"""

import os as _os

# IPOPT's bundled MUMPS is built with OpenMP; on small KKT systems its threads only spin, and a
# threaded factorisation makes iteration counts vary from run to run. One thread keeps solves
# deterministic. Set before casadi loads its solver plugins; a value the user set is kept.
_os.environ.setdefault("OMP_NUM_THREADS", "1")

__version__ = "0.1.0"
