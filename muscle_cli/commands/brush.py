"""`muscle brush IN.obj -o OUT.obj --center X,Y,Z --radius R --amount M`: a scripted sculpt op."""

from __future__ import annotations

import click
import numpy as np

from muscle_cli.commands.options import FINITE, POSITIVE, FilePath, common, overwrite_opt, report_opt, units_opt
from muscle_cli.errors import InputError


def _vec(text: str, option: str) -> np.ndarray:
    try:
        v = np.array([float(t) for t in text.split(",")], dtype=np.float64)
    except ValueError:
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{option} {text}: expected three comma-separated numbers X,Y,Z")
    return v


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("input_path", metavar="IN.obj", type=FilePath(dir_okay=False))
@click.option("-o", "--output", required=True, type=FilePath(dir_okay=False), help="Sculpted OBJ.")
@click.option("--center", required=True, help="Brush centre X,Y,Z (in --units).")
@click.option("--radius", required=True, type=POSITIVE, help="Brush radius (in --units).")
@click.option("--amount", required=True, type=FINITE, help="Displacement at the centre (in --units; negative pushes in).")
@click.option("--direction", default="normal", show_default=True, help="normal, or a fixed direction X,Y,Z.")
@click.option("--falloff", type=click.Choice(["smooth", "linear"]), default="smooth", show_default=True)
@units_opt
@overwrite_opt
@report_opt
@common
def command(input_path, output, center, radius, amount, direction, falloff, units, overwrite, report_path):
    """Displace the vertices within --radius of --center by --amount along their normals (or a
    fixed direction), weighted by a smooth or linear falloff. Deterministic; vertices outside the
    brush are written back byte for byte, faces, UVs and groups untouched.

    \b
    Examples:
      muscle brush sample_data/biceps.obj -o build/biceps_sculpt.obj --center 0.0,0.06,-0.17 --radius 0.03 --amount -0.004
      muscle brush s1.obj -o s2.obj --center 1,6,-17 --radius 3 --amount 0.5 --direction 0,1,0 --units cm
    """
    from muscle_cli.geometry.brush import brush
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.meshes import read_surface
    from muscle_cli.io.obj import units_scale
    from muscle_cli.io.report import Report

    units = units or "m"  # surfaces carry no units marker: metres unless told
    s = units_scale(units)
    c = _vec(center, "--center") * s
    d = direction if direction == "normal" else _vec(direction, "--direction")
    if not isinstance(d, str) and np.linalg.norm(d) == 0:
        raise InputError(f"--direction {direction}: expected a non-zero vector")
    outs = Outputs(overwrite=overwrite, inputs=[input_path])
    out = outs.add(output)
    out_rep = outs.add(report_path, option="--report")
    mesh = read_surface(input_path, units, closed=False)
    V2 = brush(mesh.vertices, mesh.triangles, c, radius * s, amount * s, d, falloff)
    moved = np.any(V2 != mesh.vertices, axis=1)
    rep = Report("brush", units)
    rep.input("surface", input_path)
    rep["moved_vertices"] = int(moved.sum())
    rep["max_displacement_m"] = float(np.max(np.linalg.norm(V2 - mesh.vertices, axis=1))) if len(V2) else 0.0
    rep.output(out)
    with outs:
        text = mesh.copy_with(V2).to_text(units)
        outs.write(out, lambda p: p.write_text(text))
        if out_rep is not None:
            outs.write(out_rep, lambda p: p.write_text(rep.to_text()))
        outs.commit()
    click.echo(f"{output}: moved {int(moved.sum())} of {len(V2)} vertices, max {rep['max_displacement_m'] * 1e3:.3f} mm")
