"""Loads the Rust extension. It finds libmujoco through the rpath it was built with: the ``.mujoco/lib`` of the
dexco checkout that ``pip install ./python`` built it in. If that checkout has moved, the same library (MuJoCo
3.17.0) inside the ``mujoco`` Python package is used instead, when that is installed."""

from __future__ import annotations

import ctypes
import importlib.util
import os

_LIBRARY = "libmujoco.so.3.17.0"


def _load():
    try:
        from . import _dexco as module

        return module
    except ImportError as e:
        if _LIBRARY not in str(e):
            raise
        first = e
    spec = importlib.util.find_spec("mujoco")
    candidate = None
    if spec is not None and spec.submodule_search_locations:
        for folder in spec.submodule_search_locations:
            path = os.path.join(folder, _LIBRARY)
            if os.path.isfile(path):
                candidate = path
    if candidate is None:
        raise ImportError(
            f"dexco cannot find {_LIBRARY}: it was built against the .mujoco/lib folder of the dexco checkout "
            "it was installed from, which is gone; reinstall with `pip install ./python` from a checkout, "
            "or install mujoco==3.17.0 beside it"
        ) from first
    # Loaded globally, so that the extension's dependency on the same soname resolves to it.
    ctypes.CDLL(candidate, mode=ctypes.RTLD_GLOBAL)
    from . import _dexco as module

    return module


_dexco = _load()
