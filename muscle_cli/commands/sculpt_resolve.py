"""`muscle sculpt-resolve BEFORE.obj AFTER.obj -o RESOLVED.obj --collider X.obj ...`."""

from __future__ import annotations

import click

from muscle_cli.commands.options import NONNEGATIVE, FilePath, common, overwrite_opt, report_opt, units_opt


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("before", metavar="BEFORE.obj", type=FilePath(dir_okay=False))
@click.argument("after", metavar="AFTER.obj", type=FilePath(dir_okay=False))
@click.option("-o", "--output", required=True, type=FilePath(dir_okay=False), help="Resolved OBJ.")
@click.option("--collider", "colliders", multiple=True, required=True, type=FilePath(dir_okay=False),
              help="A closed surface the sculpt must not enter (bone, other muscle). Repeatable.")
@click.option("--offset", type=NONNEGATIVE, default=0.0, show_default=True,
              help="Stop this far (in --units) short of a collider, as the placement's offset hull.")
@click.option("--epsilon", type=NONNEGATIVE, default=0.0, show_default=True,
              help="Motions at or below this (in --units) count as unchanged.")
@units_opt
@overwrite_opt
@report_opt
@common
def command(before, after, output, colliders, offset, epsilon, units, overwrite, report_path):
    """Stop every sculpted vertex at the first collider hit along its motion from BEFORE to
    AFTER (optionally --offset short of it). Vertices the sculpt did not move, and moved ones
    that hit nothing, are written back exactly as in AFTER.

    \b
    Examples:
      muscle sculpt-resolve s1.obj s2.obj -o s2_resolved.obj --collider humerus.obj --collider brachialis.obj --offset 0.001
    """
    from muscle_cli.geometry.bvh import BVH
    from muscle_cli.geometry.resolve import resolve
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.meshes import check_same_mesh, read_surface
    from muscle_cli.io.obj import units_scale
    from muscle_cli.io.report import Report

    units = units or "m"  # surfaces carry no units marker: metres unless told
    outs = Outputs(overwrite=overwrite, inputs=[before, after, *colliders])
    out = outs.add(output)
    out_rep = outs.add(report_path, option="--report")
    s1 = read_surface(before, units, closed=False)
    s2 = read_surface(after, units, closed=False)
    check_same_mesh(s1, s2, before, after)
    rep = Report("sculpt-resolve", units)
    rep.input("before", before)
    rep.input("after", after)
    bvhs = []
    for c in colliders:
        m = read_surface(c, units, what="collider")
        rep.input(f"collider:{c}", c)
        bvhs.append(BVH.build(m.vertices, m.triangles))
    rep.component("bvh")
    sc = units_scale(units)
    res = resolve(s1.vertices, s2.vertices, bvhs, offset * sc, epsilon * sc)
    rep["moved"] = int(res.moved.sum())
    rep["stopped"] = int(res.stopped.sum())
    rep["max_stop_distance_m"] = float(res.shortfall.max()) if len(res.shortfall) else 0.0
    rep["colliders_considered"] = [colliders[i] for i in res.considered]
    rep["colliders_skipped"] = [colliders[i] for i in res.skipped]
    rep["offset_m"] = offset * sc
    rep["started_inside"] = int(res.started_inside.sum())
    if res.started_inside.any():
        from muscle_cli.commands.options import log

        log.warning("%d sculpted vertices start inside a collider in %s (that state was not resolved); "
                    "they are left where %s puts them", int(res.started_inside.sum()), before, after)
    rep.output(out)
    text = s2.copy_with(res.V).to_text(units)
    with outs:
        outs.write(out, lambda p: p.write_text(text))
        if out_rep is not None:
            outs.write(out_rep, lambda p: p.write_text(rep.to_text()))
        outs.commit()
    click.echo(f"{output}: {rep['moved']} vertices sculpted, {rep['stopped']} stopped at a collider "
               f"(max {rep['max_stop_distance_m'] * 1e3:.3f} mm short); colliders considered "
               f"{len(res.considered)}, skipped {len(res.skipped)}")
