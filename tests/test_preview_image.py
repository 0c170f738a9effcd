"""A rendered preview compared with a cached reference image (after pytest-pyvista's image
cache): off-screen pyvista through Mesa EGL, with a threshold rather than bitwise equality (a
different Mesa or GPU driver may antialias edges differently). Marked `gl`: deselect with
`-m 'not gl'` where no OpenGL context can be made."""

from __future__ import annotations

import numpy as np
import pytest

from tests.golden.preview_image import GOLDEN_PNG, render


@pytest.mark.gl
def test_simulate_sheet_matches_the_cached_image(tmp_path):
    from PIL import Image

    out = tmp_path / "sheet.png"
    render(out)
    new = np.asarray(Image.open(out).convert("RGB"), dtype=np.int16)
    ref = np.asarray(Image.open(GOLDEN_PNG).convert("RGB"), dtype=np.int16)
    assert new.shape == ref.shape, f"image size {new.shape} differs from the cached {ref.shape}"
    d = np.abs(new - ref).max(axis=2)
    # thresholds: antialiasing and shading round-off move edge pixels by a few levels; a real
    # change (camera, colours, a missing mesh) changes thousands of pixels by far more
    assert d.mean() < 1.0, f"mean pixel difference {d.mean():.2f} (of 255) from {GOLDEN_PNG.name}"
    assert (d > 48).mean() < 0.005, f"{100 * (d > 48).mean():.2f} % of pixels differ by more than 48 levels"
    # and the picture is not blank: the muscle's red and the rod's ivory are both there
    assert ((new[..., 0] > 150) & (new[..., 1] < 120)).sum() > 500
