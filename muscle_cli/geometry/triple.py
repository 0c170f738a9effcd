"""The scalar triple product numba kernels share (the vectorised form, for arrays of tets, is
`muscle_cli.geometry.tetmesh.tet_triple_products`)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def triple_product(ax, ay, az, bx, by, bz, cx, cy, cz):
    """``a . (b x c)`` of three vectors given by components: six times the signed volume of the
    tet (0, a, b, c), the numerator of a triangle's solid angle. Always this operation order."""
    return ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
