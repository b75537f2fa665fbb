"""The sketchmotion command-line interface (installed as the ``sketchmotion_cli`` package)."""

import os

# OpenMP threads (torch's intra-op pool, libgomp) spin while they wait for each other by default.
# On a machine busy with other work a waiting thread then burns the time slice its partner needs:
# toy runs on a loaded 2-core machine took 10 s per step instead of 0.64 s with sleeping waits
# (0.73 s on one thread). Set before torch loads the OpenMP runtime; a user's own setting stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
