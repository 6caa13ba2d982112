"""dexco from Python: the design space, hand designs, scenes, evaluations with trajectories, and run stores.

The work is done by the same Rust library as the ``dexco`` command line, so a design is checked exactly as the
CLI checks it (bad input raises ``ValueError`` with the CLI's one-line message) and ``evaluate`` gives the
metrics ``dexco evaluate`` writes, bit for bit. Tables are pandas DataFrames when pandas is installed, else lists
of dicts (one per row).

>>> import dexco
>>> d = dexco.Design(tip_friction=0.7)
>>> ev = dexco.evaluate(d, "cube", seeds=2, steps=50)
>>> ev.summary["rotation_z_rad"]["mean"]
>>> ev.trajectories[0].qpos.shape     # (51, nq): the world at every control step
"""

from __future__ import annotations

from ._core import _dexco
from .api import (
    Design,
    Evaluation,
    Run,
    Trajectory,
    codesign,
    evaluate,
    objects,
    open_run,
    params,
    scene_xml,
)

__version__ = _dexco.__version__

__all__ = [
    "Design",
    "Evaluation",
    "Run",
    "Trajectory",
    "codesign",
    "evaluate",
    "objects",
    "open_run",
    "params",
    "scene_xml",
]
