"""The grid SDF file (`muscle_cli.geometry.sdf.GridSDF` as an uncompressed .npz): the on-disk
SDF cache's format (`muscle_cli.workflows.sdf_cache`).

Arrays: ``format_version`` int64, ``origin`` (3,) float64 m, ``voxel`` float64 m, ``values``
(nx,ny,nz) float64 m, ``info_keys`` / ``info_values`` (the build statistics as float64) and
``key`` (the cache key the grid was built for, or "").
"""

from __future__ import annotations

import numpy as np

from muscle_cli.errors import InputError
from muscle_cli.geometry.sdf import GridSDF

FORMAT_VERSION = 1
_INT_INFO = ("n_winding", "n_sign_fixed", "n_ambiguous", "n_components")


def write_sdf(path, grid: GridSDF) -> None:
    """Write ``grid`` to ``path`` (.npz, uncompressed). Not atomic by itself (the cache writes
    through `muscle_cli.io.atomic.atomic_write`)."""
    keys = sorted(k for k in grid.info if k != "key")
    with open(path, "wb") as fh:
        np.savez(fh, format_version=np.int64(FORMAT_VERSION), origin=grid.origin, voxel=np.float64(grid.voxel),
                 values=grid.values, info_keys=np.array(keys, dtype=str),
                 info_values=np.array([float(grid.info[k]) for k in keys], dtype=np.float64),
                 key=np.array(str(grid.info.get("key", "")), dtype=str))


def read_sdf(path) -> GridSDF:
    """Read a grid written by `write_sdf`; `InputError` when the file is not one (or of another
    format version)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            ver = int(z["format_version"])
            if ver != FORMAT_VERSION:
                raise InputError(f"{path}: SDF format version {ver}, expected {FORMAT_VERSION}")
            info = {str(k): float(v) for k, v in zip(z["info_keys"], z["info_values"])}
            for k in _INT_INFO:
                if k in info:
                    info[k] = int(info[k])
            key = str(z["key"])
            if key:
                info["key"] = key
            return GridSDF(z["origin"], float(z["voxel"]), z["values"], info)
    except InputError:
        raise
    except Exception as e:
        raise InputError(f"{path}: not a muscle_cli SDF file ({type(e).__name__}: {e})") from None
