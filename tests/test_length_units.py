"""Length options follow the run's unit (issue 16): the sample arm scaled to centimetres, placed
and simulated with every length option given in cm, lands where the metre run lands, times 100.

The cm scene is the metre scene written in cm: the cage VTU with its units marker (cm), the
bone and near-selector meshes as OBJ text in cm, the constraints with ``"units": "cm"`` and every
length (sphere centres and radii, pivots, translations, near distances) times 100. Inside, every
command works in metres, so the two runs solve the same problem but for the round-off of the
unit conversion (one multiplication per coordinate, ~1e-16 relative).
"""

from __future__ import annotations

import json
import shutil

import meshio
import numpy as np
import pytest
from conftest import ROOT, SAMPLE

# the golden test's cage of the sample biceps (500 tets, bare: its boundary is its render surface),
# committed, so no tetra run: each of the four runs takes a second or two
CAGE = ROOT / "tests" / "golden" / "arm_small" / "biceps.vtu"
LENGTH_KEYS = ("center", "radius", "min", "max", "translate", "pivot", "distance")
# 1e-9 relative is the bound. The runs differ only by the conversion's round-off
# (~1e-16 of a coordinate), which Newton's iterations carry through; a length option read in
# the wrong unit (0.2 cm as 0.2 m) moves the result by millimetres, 1e-2 relative.
REL = 1e-9


def scaled(doc, k: float):
    """A constraints document with every length times k."""
    if isinstance(doc, dict):
        return {key: (np.multiply(v, k).tolist() if key in LENGTH_KEYS else scaled(v, k)) for key, v in doc.items()}
    if isinstance(doc, list):
        return [scaled(v, k) for v in doc]
    return doc


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """(metre folder, cm folder): the biceps cage, humerus, forearm, brachialis and the place
    and simulate constraints of the sample arm, in m and in cm."""
    from muscle_cli import api
    from muscle_cli.io.cage import write_cage

    d = tmp_path_factory.mktemp("lengths")
    cage = api.read_cage(CAGE)
    for units in ("m", "cm"):
        (d / units).mkdir()
        write_cage(d / units / "biceps.vtu", cage, units)
        for mesh in ("humerus", "forearm", "brachialis"):
            surface = api.read_surface(SAMPLE / f"{mesh}.obj")
            (d / units / f"{mesh}.obj").write_text(surface.to_text(units))
    for name in ("place_biceps", "simulate_arm"):
        shutil.copy(SAMPLE / f"{name}.json", d / "m" / f"{name}.json")
        doc = scaled(json.loads((SAMPLE / f"{name}.json").read_text()), 100.0)
        (d / "cm" / f"{name}.json").write_text(json.dumps({**doc, "units": "cm"}))
    return d / "m", d / "cm"


def assert_scaled(m_file, cm_file):
    """The cm file's coordinates are the metre file's times 100, to REL of the largest."""
    a, b = meshio.read(m_file).points * 100.0, meshio.read(cm_file).points
    assert np.max(np.abs(b - a)) <= REL * np.max(np.abs(a)), np.max(np.abs(b - a)) / np.max(np.abs(a))


def test_place_and_simulate_in_cm_are_the_metre_runs_times_100(cli, scenes, tmp_path):
    m, cm = scenes
    runs = {}
    # a 1 cm hull: a dozen of the cage's boundary nodes start inside it around the humerus, so
    # the contact pushes from the first step and the positions depend on the offset's unit
    for d, offset, voxel, units in ((m, "0.01", "0.005", []), (cm, "1.0", "0.5", ["--units", "cm"])):
        r = cli("place", d / "biceps.vtu", "--constraints", d / "place_biceps.json", "--bone", d / "humerus.obj",
                "--steps", "2", "--collision-offset", offset, "--voxel", voxel, "-o", d / "placed.vtu",
                "--report", d / "place.json", "--sdf-cache", tmp_path / "sdf", *units, "-q")
        assert r.code == 0, r.err
        # simulate (the cage: simulate_arm.json selects the unplaced biceps' insertion) without
        # --units: the cage's marker (cm) is the run's unit. StVK, not the muscle material: from
        # the rest state the muscle material's step is not a continuous function of the rest
        # points (a 1e-15 relative change of them moves a free, fully active biceps' first step
        # by 0.7 %, in metres alone), so no unit conversion could be shown equal to 1e-9 with it
        r = cli("simulate", d / "biceps.vtu", "--constraints", d / "simulate_arm.json", "--material", "stvk",
                "--bone", d / "humerus.obj", "--bone", d / "forearm.obj",
                "--duration", "0.02", "--collision-offset", offset, "--voxel", voxel, "-o", d / "sim",
                "--sdf-cache", tmp_path / "sdf", "-q")
        assert r.code == 0, r.err
        runs[d] = json.loads((d / "place.json").read_text()), json.loads((d / "sim" / "report.json").read_text())
    assert runs[cm][0]["contact_ramp"]["start_inside"]["humerus"]["vertices"] >= 10   # the contact acted
    assert_scaled(m / "placed.vtu", cm / "placed.vtu")
    frames = sorted(p.relative_to(m / "sim") for p in (m / "sim" / "biceps").glob("*.vtu"))
    assert len(frames) == 2   # 0.02 s at 24 fps: t = 0 and the last step
    for f in frames:
        assert_scaled(m / "sim" / f, cm / "sim" / f)
    for rm, rc in zip(runs[m], runs[cm]):
        assert rc["units"] == "cm" and rm["units"] == "m"
        # the reports give the lengths in m: the same hull and voxel in both runs
        assert rc["options"]["collision_offset_m"] == pytest.approx(0.01, rel=1e-15)
        assert rm["options"]["collision_offset_m"] == 0.01
        assert [g["voxel_m"] for g in rc["scene"]["sdf"]] == pytest.approx([g["voxel_m"] for g in rm["scene"]["sdf"]],
                                                                           rel=1e-15)
        assert rc["newton_iterations"] == rm["newton_iterations"]
