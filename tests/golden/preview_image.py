"""The reference preview for tests/test_preview_image.py: `render.simulate_sheet` of a fixed
synthetic scene (a bent, half-activated spindle beside a bone-coloured rod), small and fully
deterministic. `make golden` rewrites tests/golden/preview_sheet.png from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

GOLDEN_PNG = Path(__file__).resolve().parent / "preview_sheet.png"


def _spindle(n_ring=24, n_len=30, length=0.1, radius=0.012, bend=0.0):
    t = np.linspace(0, 1, n_len)
    r = radius * np.sin(np.pi * t) + 1e-4
    a = np.linspace(0, 2 * np.pi, n_ring, endpoint=False)
    V = np.array([[r[i] * np.cos(a[j]) + bend * np.sin(np.pi * t[i]), r[i] * np.sin(a[j]), -length * t[i]]
                  for i in range(n_len) for j in range(n_ring)])
    F = []
    for i in range(n_len - 1):
        for j in range(n_ring):
            p, q = i * n_ring + j, i * n_ring + (j + 1) % n_ring
            F += [[p, q, q + n_ring], [p, q + n_ring, p + n_ring]]
    return V, np.array(F)


def render(path: Path) -> None:
    from muscle_cli.render import simulate_sheet

    bone, bf = _spindle(radius=0.004)
    bone[:, 0] -= 0.03
    frames = []
    for t, a, bend in ((0.0, 0.0, 0.0), (0.5, 0.5, 0.01)):
        V, F = _spindle(bend=bend)
        frames.append((t, [("spindle", V, F, a)], [("rod", bone, bf)]))
    simulate_sheet(path, frames, title="reference", cols=2, panel=(240, 300), view=(0.0, -1.0, 0.0))
