"""`muscle tetra SURFACE -o CAGE.vtu`: tet cage, embedded render mesh, fibre field, regions.

Thin wiring: the numerics are in `muscle_cli.geometry.tetra` (meshers, hitting a tet count),
`muscle_cli.geometry.remesh` (the cage surface), `muscle_cli.geometry.embed` and
`muscle_cli.geometry.fibres`; the preview in `muscle_cli.render`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import click
import numpy as np

from muscle_cli.commands.options import (FilePath, FiniteFloat, check_tets, common, log, max_tets_opt, overwrite_opt,
                                         preview_opt, report_opt, units_opt)
from muscle_cli.errors import ComputeError, InputError

DEFAULT_TARGET = 2000
# --tendon auto: a cross-section under 0.35 of the belly's radius is tendon. On the BodyParts3D
# biceps the belly is 14-21 mm, the tendons 2.4-6 mm and the belly's tapers 8-12 mm (measured).
DEFAULT_TENDON_RATIO = 0.35
# m: 0.1 mm, well under the distances by which render vertices stick out of a default cage (0.3 to
# 2.6 mm on the sample biceps), so it adds little volume, and far above round-off
DEFAULT_ENCLOSE_MARGIN = 1e-4


def parse_selector(text: str, option: str):
    """A constraints-file selector (`box`, `sphere`, `nodes`, `near`, `all`, `any`) from a JSON
    string given on the command line; lengths in metres; `near` mesh paths relative to the
    current folder. `InputError` naming the option on bad JSON or a bad selector."""
    from muscle_cli.io.constraints import parse_selector as parse

    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as e:
        why = f"{e.msg} at column {e.colno}" if isinstance(e, json.JSONDecodeError) else "nested too deeply"
        raise InputError(f"{option}: invalid JSON selector ({why}); expected e.g. "
                         '\'{"sphere": {"center": [0, 0, 0], "radius": 0.01}}\'') from None
    return parse(data, option)


def tetgen_failure(e, surface: Path, *, target_tets: int | None, max_volume: float | None, cage_faces: int | None,
                   min_dihedral: float, radius_edge: float, enclose: bool, margin: float,
                   in_enclose: bool = False) -> ComputeError:
    """The one-line `ComputeError` for a `muscle_cli.geometry.tetra.TetGenError` ``e`` met while
    meshing ``surface`` with these options (``in_enclose``: meshing the pushed --enclose surface):
    TetGen's own words and the options to try. TetGen's internal errors (``repair_tet``,
    ``flipnm``, ...) depend on the exact surface and bounds it is given, so a tet count or volume
    bound 10 % either side (a different cage surface, different Steiner points), a lower
    --min-dihedral (a looser bound for TetGen's refinement and sliver removal; tetra mends slivers
    to 8 degrees itself afterwards) or fTetWild (another algorithm) gets through."""
    import importlib.util

    selfx = "self-intersect" in e.detail.lower()
    tries = []
    if cage_faces:
        tries.append(f"--cage-faces {round(0.9 * cage_faces)} or {round(1.1 * cage_faces)}")
    elif target_tets:
        tries.append(f"--target-tets {round(0.9 * target_tets)} or {round(1.1 * target_tets)}")
    if max_volume:
        tries.append(f"--max-volume {0.8 * max_volume:.3g} or {1.25 * max_volume:.3g}")
        if not cage_faces:
            tries.append(f"--target-tets {DEFAULT_TARGET} instead of --max-volume (a remeshed cage surface)")
    if in_enclose:
        tries.append(f"--enclose-margin {2 * margin:g}")
    if not selfx:
        if min_dihedral > 5.0:
            tries.append(f"--min-dihedral 5 (it was {min_dihedral:g})")
        elif radius_edge < 2.0:
            tries.append(f"--radius-edge 2 (it was {radius_edge:g})")
    if not enclose:  # fTetWild makes its own boundary: it does not go with --enclose
        have = importlib.util.find_spec("pytetwild") is not None
        tries.append("--mesher ftetwild" + ("" if have else " (pip install pytetwild)"))
    where = "the --enclose surface" if in_enclose else "the cage"
    advice = tries[0] if len(tries) == 1 else ", ".join(tries[:-1]) + ", or " + tries[-1]
    return ComputeError(f"{surface}: TetGen failed meshing {where} ({e.detail.rstrip('.')}); its failures depend on "
                        f"the exact surface and bounds, so try {advice}")


def _read_input(path: Path, units: str, repair: bool, strict: bool):
    """The input surface (ObjMesh), repaired with MeshFix when asked and needed; returns
    (mesh, repaired: bool). ``strict``: the surface is meshed as it is, so it must not cross itself
    (a remeshed cage is made from the winding-number solid and does not mind)."""
    from muscle_cli.geometry.surface import validate_surface
    from muscle_cli.geometry.tetra import check_self_intersections, repair_surface
    from muscle_cli.io.meshes import SURFACE_FORMATS, check_suffix, read_surface
    from muscle_cli.io.obj import ObjMesh, read_obj, units_scale

    try:
        m = read_surface(path, units)
        if strict:
            check_self_intersections(m.vertices, m.triangles, str(path), m.triangle_face)
        if not repair:
            return m, False
    except InputError:
        if not repair:
            raise
    suf = check_suffix(path, SURFACE_FORMATS, "surface")
    if suf == ".obj":
        raw = read_obj(path, units)
        V, T = raw.vertices, raw.triangles
    else:
        from muscle_cli.io.meshes import check_header, read_meshio

        check_header(path, suf)
        mm = read_meshio(path, SURFACE_FORMATS[suf])
        V = np.asarray(mm.points, dtype=np.float64)[:, :3] * units_scale(units)
        T = np.concatenate([c.data for c in mm.cells if c.type == "triangle"]).astype(np.int64)
    V2, T2 = repair_surface(V, T, str(path))
    validate_surface(V2, T2, f"{path} (after --repair)")
    check_self_intersections(V2, T2, f"{path} (after --repair)")
    return ObjMesh.from_triangles(V2, T2, units=units), True


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("surface", type=FilePath(dir_okay=False))
@click.option("-o", "--output", required=True, type=FilePath(dir_okay=False),
              help="Cage VTU to write; the render mesh goes next to it as NAME.render.obj.")
@click.option("--target-tets", type=click.IntRange(min=20), default=None,
              help=f"Aim for this many tets (within 15 %%); picks the cage surface's resolution and the volume bound. "
                   f"Default {DEFAULT_TARGET} when neither --max-volume nor --cage-faces is given.")
@click.option("--max-volume", type=FiniteFloat(min=0, min_open=True), default=None,
              help="TetGen's volume bound per tet, in m^3 (SI like every option; --units applies to mesh files).")
@click.option("--min-dihedral", type=FiniteFloat(min=0, max=25), default=10.0, show_default=True,
              help="TetGen's minimum dihedral angle bound, degrees.")
@click.option("--radius-edge", type=FiniteFloat(min=1.0, min_open=True), default=1.5, show_default=True,
              help="TetGen's radius-edge ratio bound (-q).")
@click.option("--cage-faces", type=click.IntRange(min=20), default=None,
              help="Isotropically remesh a copy of the surface to about this many triangles first (a cage coarser than the render mesh).")
@click.option("--render", "render_path", type=FilePath(dir_okay=False), default=None,
              help="Render mesh to embed (default: the input surface at full resolution).")
@click.option("--origin", default=None, help='Selector JSON for the origin nodes, e.g. \'{"sphere": {"center": [0, 0, 0], "radius": 0.01}}\' (m).')
@click.option("--insertion", default=None, help="Selector JSON for the insertion nodes (default for both: the extreme ends along the principal axis).")
@click.option("--tendon-fraction", type=FiniteFloat(min=0, max=0.5, max_open=True), default=0.1, show_default=True,
              help="Tets with harmonic coordinate u < F or u > 1-F are tendon (region 1).")
@click.option("--tendon", "tendon_mode", type=click.Choice(["fraction", "auto"]), default="fraction", show_default=True,
              help="How tendon tets are chosen: by --tendon-fraction of the harmonic coordinate, or 'auto' by the "
                   "muscle's shape (cross-sections thinner than --tendon-ratio times the belly's).")
@click.option("--tendon-ratio", type=FiniteFloat(min=0, max=1, min_open=True, max_open=True), default=None,
              help=f"With --tendon auto: a cross-section whose radius is under this times the belly's is tendon. "
                   f"Default {DEFAULT_TENDON_RATIO:g}.")
@click.option("--mesher", type=click.Choice(["tetgen", "ftetwild"]), default="tetgen", show_default=True,
              help="TetGen (default) or fTetWild (needs the pytetwild package).")
@click.option("--repair", is_flag=True, help="Repair an invalid input surface with MeshFix (pymeshfix) instead of refusing it.")
@click.option("--enclose", is_flag=True,
              help="Push the cage surface out, locally, until every render vertex is inside it by --enclose-margin (TetGen only).")
@click.option("--enclose-margin", type=FiniteFloat(min=0, min_open=True), default=None,
              help=f"How far inside the cage every render vertex must be with --enclose, in m. Default {DEFAULT_ENCLOSE_MARGIN:g}.")
@max_tets_opt
@units_opt
@overwrite_opt
@report_opt
@preview_opt
@common
def command(surface, output, target_tets, max_volume, min_dihedral, radius_edge, cage_faces, render_path,
            origin, insertion, tendon_fraction, tendon_mode, tendon_ratio, mesher, repair, enclose, enclose_margin,
            tet_limit, units, overwrite, report_path, preview_path):
    """Tet cage, embedded render mesh, fibre field and tendon/belly regions from a surface.

    The cage surface is an isotropic remesh of a copy of SURFACE (TetGen keeps every boundary
    triangle, so a full-resolution render surface would give tens of thousands of tets); the
    render mesh keeps its full resolution and is embedded (containing tet + barycentric weights
    per vertex). Fibres follow the gradient of a harmonic field from origin to insertion.
    With --enclose the cage surface is pushed out where render vertices stick out of it, so
    that the cage contains the whole render mesh (the report gives the volume it added).

    \b
    Examples:
      muscle tetra sample_data/biceps.obj -o biceps.vtu --target-tets 2000 --preview biceps_tetra.png
      muscle tetra brachialis.obj -o brachialis.vtu --cage-faces 800 --max-volume 5e-8
      muscle tetra biceps.obj -o b.vtu --origin '{"sphere": {"center": [0, 0.03, 0], "radius": 0.01}}' \\
          --insertion '{"sphere": {"center": [0, 0.03, -0.33], "radius": 0.01}}' --report b.json
      muscle tetra sample_data/biceps.obj -o biceps_enclosed.vtu --target-tets 2000 --enclose --enclose-margin 2e-4
    """
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.cage import Cage, render_sidecar, write_cage
    from muscle_cli.io.report import Report, Timings

    units = units or "m"  # surfaces carry no units marker: metres unless told
    rep = Report("tetra", units)  # its clock starts here: wall_time_s covers the whole command
    timings = Timings()
    lap = timings.lap

    surface = Path(surface)
    if target_tets is not None and max_volume is not None:
        raise InputError("--target-tets and --max-volume both given; expected one of them (the target sets the volume bound)")
    if (origin is None) != (insertion is None):
        raise InputError(f"{'--origin' if origin else '--insertion'} given alone; expected both --origin and --insertion, or neither")
    if enclose_margin is not None and not enclose:
        raise InputError(f"--enclose-margin {enclose_margin:g} given without --enclose; pass --enclose too")
    if enclose and mesher != "tetgen":
        raise InputError(f"--enclose needs --mesher tetgen (--mesher {mesher} makes its own boundary surface)")
    margin = DEFAULT_ENCLOSE_MARGIN if enclose_margin is None else enclose_margin
    if tendon_ratio is not None and tendon_mode != "auto":
        raise InputError(f"--tendon-ratio {tendon_ratio:g} given without --tendon auto; pass --tendon auto too")
    ratio = DEFAULT_TENDON_RATIO if tendon_ratio is None else tendon_ratio
    if target_tets is None and max_volume is None and cage_faces is None:
        target_tets = DEFAULT_TARGET
    for opt, n in (("--target-tets", target_tets), ("--cage-faces", cage_faces)):
        if n is not None:  # a closed surface of F faces bounds at least about F/2 tets
            check_tets(n if opt == "--target-tets" else n / 2, tet_limit, f"{opt} {n}")
    sel_o = parse_selector(origin, "--origin") if origin else None
    sel_i = parse_selector(insertion, "--insertion") if insertion else None
    from muscle_cli.io.constraints import selector_files

    inputs = [surface] + ([Path(render_path)] if render_path else []) + selector_files(sel_o) + selector_files(sel_i)
    outs = Outputs(overwrite=overwrite, inputs=inputs)
    vtu = outs.add(output, "--output")
    side = outs.add(render_sidecar(vtu), "--output (render sidecar)")
    rep_p = outs.add(report_path, "--report")
    prev_p = outs.add(preview_path, "--preview")
    if vtu.suffix.lower() != ".vtu":
        raise InputError(f"--output {vtu}: expected a .vtu file")

    with outs:
        t0 = time.perf_counter()
        from muscle_cli.geometry.fibres import default_ends, fibre_directions, harmonic_field, regions
        from muscle_cli.geometry.surface import signed_volume
        from muscle_cli.geometry.tetra import mesh_cage, tet_quality
        from muscle_cli.io.meshes import read_surface

        remeshed = bool(target_tets or cage_faces) and mesher == "tetgen"
        mesh, repaired = _read_input(surface, units, repair, strict=not remeshed and mesher == "tetgen")
        render = mesh
        if render_path:
            render = read_surface(render_path, units, closed=False, what="render surface")
        t0 = lap("read_and_check", t0)
        surf_vol = signed_volume(mesh.vertices, mesh.triangles)
        if max_volume is not None and not target_tets:  # each tet at most max_volume: at least this many
            check_tets(surf_vol / max_volume, tet_limit, f"--max-volume {max_volume:g} m^3 (the surface holds {surf_vol:.3g} m^3)")
        from muscle_cli.geometry.diagnose import diagnose, findings

        diag = diagnose(mesh.vertices, mesh.triangles)
        for line in findings(diag, remeshed):
            log.warning(f"{surface}: {line}")
        t0 = lap("diagnose", t0)

        from muscle_cli.geometry.tetra import TetGenError

        failed = dict(surface=surface, target_tets=target_tets, max_volume=max_volume, cage_faces=cage_faces,
                      min_dihedral=min_dihedral, radius_edge=radius_edge, enclose=enclose, margin=margin)
        try:
            cm = mesh_cage(mesh.vertices, mesh.triangles, target_tets=target_tets, max_volume=max_volume,
                           cage_faces=cage_faces, radius_edge=radius_edge, min_dihedral=min_dihedral, mesher=mesher)
        except TetGenError as e:
            raise tetgen_failure(e, **failed) from None
        X, T = cm.X, cm.T
        for line in cm.log:
            log.debug(line)
        t0 = lap("cage_surface_and_tets", t0)
        timings.update({f"cage_surface_and_tets.{k[:-2]}": v for k, v in cm.timings.items()})
        enc = None
        if enclose:
            from muscle_cli.geometry.enclose import enclose as enclose_surface
            from muscle_cli.geometry.tetra import CageSurface, mend_slivers, tetrahedralize

            enc = enclose_surface(cm.surface.V, cm.surface.F, render.vertices, margin)
            # the volume bound scaled with the volume, so the tet count stays where the search put it
            mv = cm.max_volume * (1.0 + enc.volume_increase) if cm.max_volume else None
            try:
                cm.X, cm.T = tetrahedralize(enc.V, cm.surface.F, mesher="tetgen", max_volume=mv, radius_edge=radius_edge,
                                            min_dihedral=min_dihedral)
            except TetGenError as e:
                raise tetgen_failure(e, **failed, in_enclose=True) from None
            cm.surface = CageSurface(enc.V, cm.surface.F, cm.surface.h, cm.surface.attempts, cm.surface.thin)
            cm.tetgen_runs += 1
            mend_slivers(cm, boundary_move=0.0)  # the pushed surface stays where it encloses
            X, T = cm.X, cm.T
            log.info(f"--enclose: {enc.outside_before} render vertices were not inside by {margin:g} m (max "
                     f"{enc.outside_max_before_m * 1000:.3g} mm outside); {enc.moved_vertices} cage vertices pushed "
                     f"out by up to {enc.push.max() * 1000:.3g} mm in {enc.iterations} iterations, "
                     f"{100 * enc.volume_increase:+.2f} % volume")
            t0 = lap("enclose", t0)
        q = tet_quality(X, T)
        if q["inverted_tets"]:
            raise ComputeError(f"{mesher} returned {q['inverted_tets']} inverted or flat tets; expected none")
        cs = cm.surface
        if cs.h is not None and mesher == "tetgen":
            log.info(f"cage surface: remeshed to {len(cs.F)} faces (edge {cs.h * 1000:.3g} mm) from {len(mesh.triangles)} triangles")
        t0 = lap("quality", t0)

        # fibres and regions
        from muscle_cli.io.cage import boundary_faces

        bnodes = np.unique(boundary_faces(T))
        if sel_o is not None:
            from muscle_cli.geometry.selectors import selector_mask

            cache: dict = {}
            o_idx = np.flatnonzero(selector_mask(sel_o, X, cache, units))
            i_idx = np.flatnonzero(selector_mask(sel_i, X, cache, units))
            for name, idx, txt in (("--origin", o_idx, origin), ("--insertion", i_idx, insertion)):
                if len(idx) == 0:
                    lo, hi = X.min(axis=0), X.max(axis=0)
                    raise InputError(f"{name} {txt}: picks no node of the cage ({len(X)} nodes within "
                                     f"{np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()} m)")
            both = np.intersect1d(o_idx, i_idx)
            if len(both):
                raise InputError(f"--origin and --insertion both pick {len(both)} node(s) (first is node {int(both[0])}); expected disjoint ends")
        else:
            o_idx, i_idx = default_ends(X, bnodes)
        u = harmonic_field(X, T, o_idx, i_idx)
        fibre = fibre_directions(X, T, u)
        t0 = lap("fibres", t0)

        # embedding
        from muscle_cli.geometry.embed import embed_points, reconstruct

        emb = embed_points(X, T, render.vertices)
        err = np.linalg.norm(reconstruct(X, T, emb.tet, emb.weights) - render.vertices, axis=1)
        t0 = lap("embedding", t0)
        tendon_info = None
        if tendon_mode == "auto":
            from muscle_cli.geometry.fibres import tendon_by_geometry

            u_render = np.clip(reconstruct(u[:, None], T, emb.tet, emb.weights)[:, 0], 0.0, 1.0)
            region, tendon_info = tendon_by_geometry(T, u, u_render, render.vertices, ratio)
        else:
            region = regions(T, u, tendon_fraction)
        t0 = lap("regions", t0)

        cage = Cage(X, T, fibre=fibre, region=region, embed_tet=emb.tet, embed_weights=emb.weights, render=render)
        outs.write(vtu, lambda tmp: write_cage(tmp, cage, units))
        outs.write(side, lambda tmp: tmp.write_text(render.to_text(units), encoding="utf-8", errors="surrogateescape"))
        t0 = lap("write", t0)
        if prev_p is not None:
            from muscle_cli.render import tetra_preview

            outs.write(prev_p, lambda tmp: tetra_preview(tmp, X, T, fibre, region, render.vertices, render.triangles,
                                                         title=f"{surface.name}: {len(T)} tets, {len(X)} nodes"))
            t0 = lap("preview", t0)

        n_out = int(emb.outside.sum())
        vol_err = q["volume_m3"] / surf_vol - 1.0
        summary = (f"{vtu}: {len(T)} tets, {len(X)} nodes"
                   + (f" (target {target_tets})" if target_tets else "")
                   + f"; cage surface {len(cs.F)} faces" + (f" (remeshed, edge {cs.h * 1000:.3g} mm)" if cs.h else " (input surface)")
                   + f"; volume {q['volume_m3']:.6g} m^3 ({100 * vol_err:+.2f} % vs surface)"
                   + f"; dihedral {q['dihedral_min_deg']:.1f}..{q['dihedral_max_deg']:.1f} deg"
                   + f"; render vertices {len(render.vertices)} embedded, {n_out} outside"
                   + (f" (enclosed by {margin:g} m, {100 * enc.volume_increase:+.2f} % volume)" if enc else "")
                   + (f" (max {emb.distance.max() * 1000:.3g} mm)" if n_out else "")
                   + f"; tendon tets {int(region.sum())}")
        if rep_p is not None:
            rep.input("surface", surface)
            if render_path:
                rep.input("render", render_path)
            for p in (vtu, side, prev_p):
                if p is not None:
                    rep.output(p)
            for c in (["repair"] if repaired else []) + (["remesh"] if cs.h is not None and mesher == "tetgen" else []) + \
                    (["enclose"] if enc else []) + [mesher, "embedding", "fibres", "regions"] + (["preview"] if prev_p else []):
                rep.component(c)
            rep["mesher"] = mesher
            rep["options"] = {"target_tets": target_tets, "max_volume_m3": max_volume, "cage_faces": cage_faces,
                              "min_dihedral_deg": min_dihedral, "radius_edge": radius_edge,
                              "tendon_fraction": tendon_fraction, "tendon": tendon_mode,
                              "tendon_ratio": ratio if tendon_mode == "auto" else None, "repair": repair, "enclose": enclose,
                              "enclose_margin_m": margin if enclose else None}
            rep["cage_surface"] = {"remeshed": cs.h is not None, "faces": int(len(cs.F)), "vertices": int(len(cs.V)),
                                   "edge_length_m": cs.h, "remesh_attempts": cs.attempts,
                                   "input_triangles": int(len(mesh.triangles))}
            rep["input_surface"] = diag.to_dict()
            if cm.solid is not None:
                sol = cm.solid
                rep["solid"] = {"voxel_m": sol.voxel, "distance_band_m": sol.band, "volume_m3": sol.volume_m3,
                                "pieces_dropped": sol.dropped, "grid": sol.sdf}
            rep["thin_parts"] = cs.thin
            rep["slivers"] = cm.slivers
            rep["max_volume_used_m3"] = cm.max_volume
            rep["mesher_runs"] = cm.tetgen_runs
            rep["search"] = cm.log
            rep.data.update(q)
            rep["surface_volume_m3"] = surf_vol
            rep["volume_error"] = vol_err
            rep["embedding"] = {"vertices": int(len(render.vertices)), "outside": n_out,
                                "outside_max_m": float(emb.distance.max()) if n_out else 0.0,
                                "outside_mean_m": float(emb.distance[emb.outside].mean()) if n_out else 0.0,
                                "reconstruction_error_max_m": float(err.max())}
            if enc is not None:
                rep["enclose"] = {"margin_m": margin, "iterations": enc.iterations,
                                  "render_not_inside_before": enc.outside_before,
                                  "render_outside_max_before_m": enc.outside_max_before_m,
                                  "render_min_inside_m": enc.min_inside_m,
                                  "cage_vertices_pushed": enc.moved_vertices, "cage_vertices": int(len(enc.V)),
                                  "push_max_m": float(enc.push.max()), "push_mean_m": float(enc.push.mean()),
                                  "volume_before_m3": enc.volume_before_m3, "volume_after_m3": enc.volume_after_m3,
                                  "volume_increase": enc.volume_increase}
            rep["fibres"] = {"origin_nodes": int(len(o_idx)), "insertion_nodes": int(len(i_idx)),
                             "ends": "selectors" if sel_o is not None else "principal axis extremes"}
            rep["regions"] = {"belly_tets": int((region == 0).sum()), "tendon_tets": int((region == 1).sum()),
                              "rule": tendon_mode, **({"auto": tendon_info} if tendon_info else {})}
            rep["timings_s"] = timings
            outs.write(rep_p, lambda tmp: tmp.write_text(rep.to_text()))
        outs.commit()
    click.echo(summary)
