"""Writing VTU files with field data (VTK's ``<FieldData>``), which meshio reads but does not write.

`write_vtu` lets meshio write the mesh and adds the ``<FieldData>`` block in VTK's compressed
binary encoding (the one meshio uses for the other arrays); ParaView and meshio both read it back.
"""

from __future__ import annotations

import base64
import zlib
from pathlib import Path

import numpy as np

_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32",
              np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32", np.dtype(np.uint8): "UInt8"}


def field_array_xml(name: str, arr: np.ndarray) -> str:
    """One ``<DataArray>`` of ``arr`` ((k,) or (k, c); float64/32, int64/32 or uint8, anything
    else as float64), zlib-compressed and base64-encoded as VTK writes it."""
    arr = np.ascontiguousarray(arr)
    if arr.dtype not in _VTK_TYPES:
        arr = arr.astype(np.float64)
    ncomp = 1 if arr.ndim == 1 else int(np.prod(arr.shape[1:]))
    raw = arr.tobytes()
    block = 32768
    blocks = [raw[i:i + block] for i in range(0, len(raw), block)] or [b""]
    comp = [zlib.compress(b) for b in blocks]
    last = len(blocks[-1])
    header = np.array([len(blocks), block, last] + [len(c) for c in comp], dtype=np.uint32)
    payload = base64.b64encode(header.tobytes()).decode() + base64.b64encode(b"".join(comp)).decode()
    return (f'<DataArray type="{_VTK_TYPES[arr.dtype]}" Name="{name}" NumberOfComponents="{ncomp}" '
            f'NumberOfTuples="{len(arr)}" format="binary">\n{payload}\n</DataArray>\n')


def write_vtu(path: str | Path, mesh, field_data: dict[str, np.ndarray]) -> None:
    """Write the meshio ``mesh`` as VTU at ``path`` with ``field_data`` (name -> array, in that
    order) as its ``<FieldData>``. Not atomic by itself: commands write through
    `muscle_cli.io.atomic`."""
    import meshio

    p = Path(path)
    meshio.write(p, mesh, file_format="vtu")
    if not field_data:
        return
    text = p.read_text()
    tag = "<UnstructuredGrid>"
    i = text.index(tag) + len(tag)
    block = "\n<FieldData>\n" + "".join(field_array_xml(k, v) for k, v in field_data.items()) + "</FieldData>"
    p.write_text(text[:i] + block + text[i:])
