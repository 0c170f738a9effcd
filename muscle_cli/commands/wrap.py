"""`muscle wrap CAGE.vtu --from S1.obj --to S2.obj -o NEWREST.vtu`: carry a cage to a sculpt.

Thin wiring: the numerics (rigid part, closest-point displacement with falloff, fibres, quality,
repair, containment) are in `muscle_cli.geometry.wrap`; the embedding in
`muscle_cli.geometry.embed`; the preview in `muscle_cli.render`.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import click
import numpy as np

from muscle_cli.commands.options import (
    FilePath,
    FiniteFloat,
    common,
    log,
    overwrite_opt,
    preview_opt,
    report_opt,
    units_opt,
)
from muscle_cli.errors import ComputeError, InputError

# containment may get worse by this much before the command warns: the cage has fewer degrees of
# freedom than the render mesh, so a sculpt can poke a little out of it (the paper says so)
WARN_INSIDE_DROP = 0.01          # inside fraction, absolute
WARN_OUTSIDE_GROWTH = 0.5        # of the sculpt's largest displacement


def _falloff(text: str, scale: float) -> float | None:
    """--falloff: None for auto, inf for none, else a positive length in metres."""
    t = text.strip().lower()
    if t == "auto":
        return None
    if t == "none":
        return math.inf
    try:
        v = float(t)
    except ValueError:
        v = float("nan")
    if not (v > 0 and math.isfinite(v)):
        raise InputError(f"--falloff {text}: expected a positive length, 'auto' or 'none'")
    return v * scale


def _quality(q: dict) -> dict:
    keys = ("inverted_tets", "dihedral_min_deg", "dihedral_min_q01_deg", "dihedral_max_deg", "radius_edge_max",
            "radius_edge_mean", "tet_volume_min_m3", "volume_m3")
    return {k: q[k] for k in keys}


def _contain(c: dict) -> dict:
    return {k: v for k, v in c.items() if k != "signed_distance"}


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("cage_path", metavar="CAGE.vtu", type=FilePath(dir_okay=False))
@click.option("--from", "s1_path", metavar="S1.obj", required=True, type=FilePath(dir_okay=False),
              help="The render surface before the sculpt, where CAGE carries it (e.g. place's --render-out).")
@click.option("--to", "s2_path", metavar="S2.obj", required=True, type=FilePath(dir_okay=False),
              help="The sculpted render surface (same vertices and faces as S1): the new rest shape.")
@click.option("-o", "--output", required=True, type=FilePath(dir_okay=False),
              help="New rest cage VTU; S2 goes next to it as NAME.render.obj.")
@click.option("--falloff", "falloff_text", metavar="M|auto|none", default="auto", show_default=True,
              help="Depth (in the cage's units: --units, else its own marker) below the surface at which an "
                   "inner node stops following the sculpt (smoothstep); 'auto' = 1.25 x the depth of the deepest node, 'none' = no falloff.")
@click.option("--min-dihedral", type=FiniteFloat(min=0, max=60), default=5.0, show_default=True,
              help="A tet whose smallest dihedral angle falls below this (degrees) and below 0.8 of its value "
                   "before the wrap counts as degraded and is repaired, like an inverted one.")
@click.option("--repair/--no-repair", default=True, show_default=True,
              help="Relax the inner nodes around inverted or degraded tets (quasistatic, boundary fixed); "
                   "with --no-repair an inverted tet is an error.")
@units_opt
@overwrite_opt
@report_opt
@preview_opt
@common
def command(cage_path, s1_path, s2_path, output, falloff_text, min_dihedral, repair, units, overwrite, report_path,
            preview_path):
    """Carry a cage's nodes and fibres to a sculpted render surface, which becomes the new rest.

    Each node moves by the sculpt's displacement at its closest point on S1, attenuated with
    its depth (--falloff); the rigid part of the sculpt (the motion of the part it left
    untouched) moves every node. Fibres turn with each tet's deformation gradient, inverted or
    degraded tets are repaired by a quasistatic relaxation of the inner nodes around them, and
    the render mesh (S2) is embedded anew. Writes a rest cage (no 'rest' point data).

    \b
    Examples:
      muscle wrap build/biceps_placed.vtu --from build/biceps_placed.obj --to build/biceps_resolved.obj -o build/biceps_rest.vtu
      muscle wrap biceps.vtu --from biceps.render.obj --to sculpt.obj -o new.vtu --falloff 0.02 --report wrap.json --preview wrap.png
      muscle wrap arm.vtu --from s1.obj --to s2.obj -o arm2.vtu --units cm --falloff 2 --no-repair
    """
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.cage import Cage, render_sidecar, write_cage
    from muscle_cli.io.meshes import CAGE_FORMATS, check_same_mesh, check_suffix, read_cage_file, read_surface
    from muscle_cli.io.obj import units_scale
    from muscle_cli.io.report import Report, Timings

    rep = Report("wrap", units)
    timings = Timings()
    lap = timings.lap

    falloff = _falloff(falloff_text, 1.0)  # in --units: scaled to m once the cage says what they are
    check_suffix(cage_path, CAGE_FORMATS, "tet cage")
    inputs = [cage_path, str(render_sidecar(cage_path)), s1_path, s2_path]
    outs = Outputs(overwrite=overwrite, inputs=inputs)
    vtu = outs.add(output, "--output")
    side = outs.add(render_sidecar(vtu), "--output (render sidecar)")
    rep_p = outs.add(report_path, "--report")
    prev_p = outs.add(preview_path, "--preview")
    if vtu.suffix.lower() != ".vtu":
        raise InputError(f"--output {vtu}: expected a .vtu file")

    t0 = time.perf_counter()
    cage = read_cage_file(cage_path, units)
    units = rep["units"] = cage.units  # --units, else the cage's own units marker, else m
    sc = units_scale(units)
    falloff = falloff if falloff is None else falloff * sc
    s1 = read_surface(s1_path, units, closed=False, what="surface (--from)")
    s2 = read_surface(s2_path, units, closed=False, what="surface (--to)")
    check_same_mesh(s1, s2, s1_path, s2_path, "--from before, --to after the sculpt")
    if cage.render is not None and len(cage.render.vertices) != len(s1.vertices):
        raise InputError(f"{s1_path}: has {len(s1.vertices)} vertices but the render mesh of {cage_path} "
                         f"({render_sidecar(cage_path).name}) has {len(cage.render.vertices)}; expected the cage's "
                         "render mesh in the state the sculpt started from")
    t0 = lap("read", t0)

    from muscle_cli.geometry.wrap import InvertedTets, wrap_cage

    x0 = cage.points
    V1, V2, F = s1.vertices, s2.vertices, s1.triangles
    diag = float(np.linalg.norm(np.ptp(V1, axis=0)))
    s1_dev = None
    if cage.render is not None:
        s1_dev = float(np.max(np.linalg.norm(cage.render_points() - V1, axis=1)))
        if s1_dev > 1e-6 * diag:
            log.warning("%s is up to %.3g mm from where %s carries its render mesh; the wrap takes %s as the "
                        "state the cage is in", s1_path, s1_dev * 1e3, cage_path, s1_path)
    try:
        w = wrap_cage(x0, cage.rest_points(), cage.tets, cage.fibre, V1, V2, F, falloff=falloff,
                      min_dihedral=min_dihedral, repair_tets=repair)
    except InvertedTets as e:
        if e.rounds is None:
            why = "repair is off (--no-repair)"
        elif e.stuck:
            why = ("all their nodes are on the cage surface, so no inner node can be relaxed to repair them (the "
                   "sculpt folded the cage surface: a smaller sculpt step or a finer cage helps)")
        else:
            why = f"after {e.rounds} repair rounds (a larger --falloff or a smaller sculpt step helps)"
        at = e.at / sc
        raise ComputeError(f"{cage_path}: {e.count} tets inverted by the wrap, first tet {e.first} near "
                           f"[{at[0]:.4g}, {at[1]:.4g}, {at[2]:.4g}] {units}; {why}; nothing written") from None
    except ComputeError as e:
        raise ComputeError(f"{cage_path}: {e.message}; nothing written") from None
    for k, v in w.timings.items():
        timings[f"wrap.{k}"] = v
    t0 = lap("wrap", t0)
    x, nw, rp, fibre, emb = w.x, w.nodes, w.repair, w.fibre, w.embedding
    x1, boundary = nw.x, w.boundary
    q0, q1, q2, bad1, bad2, c0, c1 = (w.quality_before, w.quality_wrapped, w.quality_after, w.bad_wrapped,
                                      w.bad_after, w.contain_before, w.contain_after)
    if bad2.any():
        log.warning("%d tets have a dihedral angle below %g degrees after the wrap%s (smallest %.2f degrees)",
                    int(bad2.sum()), min_dihedral, " and its repair" if rp is not None else "", q2["dihedral_min_deg"])
    if not (np.all(np.isfinite(x)) and (fibre is None or np.all(np.isfinite(fibre)))
            and np.all(np.isfinite(emb.weights))):
        raise ComputeError(f"{cage_path}: the wrap produced non-finite positions or fibres; nothing written")

    sculpt = np.linalg.norm(V2 - V1, axis=1)
    worse_in = c0["inside_fraction"] - c1["inside_fraction"]
    worse_out = c1["outside_max_m"] - c0["outside_max_m"]
    if worse_in > WARN_INSIDE_DROP or worse_out > WARN_OUTSIDE_GROWTH * float(sculpt.max(initial=0.0)) + 1e-12:
        log.warning("the wrapped cage contains the render mesh less well than before: %.1f %% -> %.1f %% of the "
                    "vertices inside, up to %.3g -> %.3g mm outside", 100 * c0["inside_fraction"],
                    100 * c1["inside_fraction"], c0["outside_max_m"] * 1e3, c1["outside_max_m"] * 1e3)

    T = cage.tets
    new = Cage(x, T, rest=None, fibre=fibre, region=cage.region, embed_tet=emb.tet, embed_weights=emb.weights,
               render=s2, point_data=cage.point_data, cell_data=cage.cell_data)
    d = np.linalg.norm(x - x0, axis=1)
    moved = np.any(x != x0, axis=1)
    with outs:
        outs.write(vtu, lambda tmp: write_cage(tmp, new, units))
        outs.write(side, lambda tmp: tmp.write_text(s2.to_text(units), encoding="utf-8", errors="surrogateescape"))
        t0 = lap("write", t0)
        if prev_p is not None:
            from muscle_cli.render import wrap_preview

            outs.write(prev_p, lambda tmp: wrap_preview(
                tmp, x0, x, T, V1, V2, F, c0["signed_distance"], c1["signed_distance"],
                title=f"{Path(cage_path).name} -> {vtu.name}"))
            t0 = lap("preview", t0)
        if rep_p is not None:
            rep.input("cage", cage_path)
            if cage.render is not None:
                rep.input("cage_render", render_sidecar(cage_path))
            rep.input("from", s1_path)
            rep.input("to", s2_path)
            for p in (vtu, side, prev_p):
                if p is not None:
                    rep.output(p)
            for c in ["bvh", "rigid_fit", "closest_point_falloff"] + (["repair"] if rp is not None else []) + \
                    (["fibres"] if fibre is not None else []) + ["embedding"] + (["preview"] if prev_p else []):
                rep.component(c)
            G = nw.rigid
            rep["options"] = {"falloff": falloff_text, "min_dihedral_deg": min_dihedral, "repair": repair}
            rep["falloff_m"] = nw.falloff if math.isfinite(nw.falloff) else None
            rep["rigid_part"] = {"identity": G.identity, "rotation_deg": G.angle_deg,
                                 "rotation": G.R, "translation_m": G.t,
                                 "inlier_vertices": int(G.inliers.sum()), "inlier_fraction": float(G.inliers.mean()),
                                 "fit_iterations": G.iterations, "tolerance_m": G.tol}
            rep["sculpt"] = {"render_vertices": int(len(V1)), "moved_vertices": int(np.count_nonzero(sculpt)),
                             "max_displacement_m": float(sculpt.max(initial=0.0)),
                             "residual_max_m": float(np.linalg.norm(nw.residual, axis=1).max(initial=0.0))}
            rep["s1_vs_cage_render_max_m"] = s1_dev
            rep["nodes"] = {"total": int(cage.n_nodes), "boundary": int(boundary.sum()), "moved": int(moved.sum()),
                            "moved_boundary": int((moved & boundary).sum()), "moved_inner": int((moved & ~boundary).sum()),
                            "displacement_max_m": float(d.max(initial=0.0)),
                            "displacement_mean_m": float(d[moved].mean()) if moved.any() else 0.0,
                            "depth_max_m": float(nw.distance.max(initial=0.0))}
            rep["containment"] = {"before": _contain(c0), "after": _contain(c1),
                                  "inside_fraction_change": c1["inside_fraction"] - c0["inside_fraction"],
                                  "outside_max_change_m": c1["outside_max_m"] - c0["outside_max_m"]}
            rep["quality"] = {"before": _quality(q0), "after_wrap": _quality(q1), "after": _quality(q2),
                              "bad_tets_after_wrap": int(bad1.sum()), "bad_tets_after": int(bad2.sum())}
            rep["repair"] = {"needed": bool(bad1.any()), "enabled": repair, "rounds": rp.rounds if rp else 0,
                             "free_nodes": rp.free_nodes if rp else [], "newton_iterations": rp.newton_iterations if rp else [],
                             "bad_before": rp.bad_before if rp else int(bad1.sum()),
                             "bad_after": rp.bad_after if rp else int(bad2.sum()),
                             "nodes_moved": int(np.count_nonzero(np.any(x != x1, axis=1)))}
            rep["fibres"] = w.fibre_stats
            rep["embedding"] = {"vertices": int(len(V2)), "outside": int(emb.outside.sum()),
                                "outside_max_m": float(emb.distance.max(initial=0.0)),
                                "reconstruction_error_max_m": float(w.reconstruction_error.max(initial=0.0))}
            rep["timings_s"] = timings
            outs.write(rep_p, lambda tmp: tmp.write_text(rep.to_text()))
        outs.commit()
    rig = "none" if nw.rigid.identity else f"{nw.rigid.angle_deg:.3g} deg, {np.linalg.norm(nw.rigid.t) * 1e3:.4g} mm"
    click.echo(f"{vtu}: {int(moved.sum())} of {cage.n_nodes} nodes moved (max {d.max(initial=0.0) * 1e3:.4g} mm), "
               f"rigid part {rig}, falloff "
               + (f"{nw.falloff * 1e3:.4g} mm" if math.isfinite(nw.falloff) else "none")
               + f"; render vertices inside {100 * c0['inside_fraction']:.1f} % -> {100 * c1['inside_fraction']:.1f} % "
               f"(max outside {c0['outside_max_m'] * 1e3:.3g} -> {c1['outside_max_m'] * 1e3:.3g} mm)"
               f"; inverted tets {q1['inverted_tets']} after the wrap, {q2['inverted_tets']} written"
               + (f" ({rp.rounds} repair rounds)" if rp else "")
               + f"; min dihedral {q0['dihedral_min_deg']:.1f} -> {q2['dihedral_min_deg']:.1f} deg")
