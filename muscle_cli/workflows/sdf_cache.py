"""The on-disk cache of grid SDFs (bones and rigid muscles), shared by `place` and `simulate`.

A grid is keyed by the mesh's content and the grid settings (`cache_key`) and stored as
``sdf-KEY.npz`` (`muscle_cli.io.sdf`) in the cache folder, written atomically. The grids
themselves are `muscle_cli.geometry.sdf.GridSDF`'s.
"""

from __future__ import annotations

import hashlib
import logging
import struct
from pathlib import Path

import numpy as np


def cache_key(V, T, voxel, padding) -> str:
    """Hex SHA-256 of the format version, the mesh's content (V (n,3) as little-endian float64,
    T (t,3) as little-endian int64, with their shapes) and the grid settings (voxel, padding in
    m, as float64)."""
    from muscle_cli.io.sdf import FORMAT_VERSION

    V = np.ascontiguousarray(V, dtype="<f8")
    T = np.ascontiguousarray(T, dtype="<i8")
    h = hashlib.sha256()
    h.update(f"muscle_cli.GridSDF/v{FORMAT_VERSION}".encode())
    h.update(struct.pack("<qqqq", *V.shape, *T.shape))
    h.update(V.tobytes())
    h.update(T.tobytes())
    h.update(struct.pack("<dd", float(voxel), float(padding)))
    return h.hexdigest()


def load_or_build(V, T, voxel, padding, cache_dir):
    """The grid SDF of ``V`` (n,3) float64 m, ``T`` (t,3) int64 at ``voxel``/``padding`` (m) from
    ``cache_dir`` if there, else built and written there atomically (temporary file, then
    rename). Returns (the `GridSDF`, whether it was a cache hit). An unreadable or mismatching
    cache file is rebuilt; a cache folder that cannot be written (read-only, full) is warned
    about and the grid used from memory."""
    from muscle_cli.errors import InputError
    from muscle_cli.geometry.sdf import GridSDF
    from muscle_cli.io.atomic import atomic_write
    from muscle_cli.io.sdf import read_sdf, write_sdf

    key = cache_key(V, T, voxel, padding)
    cache_dir = Path(cache_dir)
    path = cache_dir / f"sdf-{key[:32]}.npz"
    if path.is_file():
        try:
            g = read_sdf(path)
            if g.info.get("key") == key:
                return g, True
        except (InputError, OSError):
            pass
    g = GridSDF.build(V, T, voxel, padding)
    g.info["key"] = key
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda p: write_sdf(p, g))
    except OSError as e:  # a cache is an optimisation: never a reason to fail the command
        logging.getLogger("muscle_cli").warning("--sdf-cache %s: cannot write the SDF there (%s); built in memory for "
                                                "this run", cache_dir, e.strerror or type(e).__name__)
    return g, False
