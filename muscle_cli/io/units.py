"""Length units of mesh files: the marker every VTU we write carries.

Every VTU we write (cages, simulate's frames) says in which unit its coordinates are, as VTU
field data (VTK's ``<FieldData>``, shown by ParaView's Information panel and read by meshio as
``mesh.field_data``):

``units``            the unit's name as ASCII codes, UInt8 (``"mm"`` is ``[109, 109]``). VTK's
                     XML ``String`` arrays would read as text in ParaView, but meshio cannot read
                     a file holding one at all, so the name travels as bytes;
``metres_per_unit``  the same as a number, Float64 (0.001 for mm), readable at a glance in ParaView.

A command that reads a VTU follows its marker when ``--units`` is not given; a marker that
contradicts ``--units`` is an `InputError`. A VTU without a marker (from another tool) reads in
``--units``, or metres. OBJ, STL, PLY and OFF files have no place for a marker: they read in
``--units``, or metres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from muscle_cli.errors import InputError
from muscle_cli.io.obj import UNITS

MARKER = "units"
MARKER_SCALE = "metres_per_unit"


def marker_fields(units: str) -> dict[str, np.ndarray]:
    """The VTU field data that marks a file's coordinates as being in ``units`` (m, cm, mm):
    ``units`` (k,) uint8, the ASCII codes of the name; ``metres_per_unit`` (1,) float64, m."""
    if units not in UNITS:
        raise ValueError(f"unknown unit {units!r}; expected one of {', '.join(UNITS)}")
    return {MARKER: np.frombuffer(units.encode("ascii"), dtype=np.uint8).copy(),
            MARKER_SCALE: np.array([UNITS[units]], dtype=np.float64)}


def read_marker(field_data: dict, path: str | Path) -> str | None:
    """The unit a VTU's field data ``field_data`` (name -> array, as meshio reads it) says its
    coordinates are in, or None when it has no ``units`` marker. `InputError` naming ``path``
    for a marker that is not one of m, cm, mm or that ``metres_per_unit`` contradicts."""
    raw = field_data.get(MARKER)
    if raw is None:
        return None
    a = np.asarray(raw).ravel()
    try:
        if a.dtype.kind not in "iu" or a.size == 0 or a.min() < 32 or a.max() > 126:
            raise ValueError
        name = bytes(a.astype(np.uint8)).decode("ascii")
    except ValueError:
        name = None
    if name not in UNITS:
        shown = repr(name) if name is not None else f"{a.size} values of type {a.dtype}"
        raise InputError(f"{path}: field data '{MARKER}' is {shown}; expected the ASCII codes of one of "
                         f"{', '.join(UNITS)} (as UInt8)")
    scale = field_data.get(MARKER_SCALE)
    if scale is not None:
        s = np.asarray(scale, dtype=np.float64).ravel()
        # the file holds the float64 we wrote, so it is exact; a relative 1e-9 only allows for
        # another tool that wrote it as text with 10 digits
        if s.size != 1 or not abs(s[0] - UNITS[name]) <= 1e-9 * UNITS[name]:
            raise InputError(f"{path}: field data '{MARKER_SCALE}' is {s.tolist()} but '{MARKER}' says {name}; "
                             f"expected [{UNITS[name]:g}]")
    return name


def file_units(path: str | Path, marker: str | None, units: str | None, units_from: str | None = None) -> str:
    """The unit to read the VTU ``path`` in, from its ``marker`` (`read_marker`, None for none)
    and the command's ``units`` (None when not given: the marker, or metres, is taken).

    A marker that differs from ``units`` is an `InputError` naming the file, its unit and where
    ``units`` come from: ``units_from`` None means the ``--units`` option, else it names the
    file the command took its units from (a run's first cage).
    """
    if units is None:
        return marker or "m"
    if marker is not None and marker != units:
        if units_from is None:
            raise InputError(f"{path}: its coordinates are in {marker} (field data '{MARKER}'), not in --units {units}; "
                             f"expected --units {marker}, or no --units (the file says its units)")
        raise InputError(f"{path}: its coordinates are in {marker} (field data '{MARKER}'), not in {units} like "
                         f"{units_from}; expected every cage of one run in the same units")
    return units

