"""`muscle place CAGE.vtu --constraints C.json -o PLACED.vtu`: physics-based placement.

An adapter: options -> `PlaceConfig` -> `muscle_cli.workflows.place.run_place` -> the summary line,
then the warnings about the outcome. The placement itself (manipulators, implicit Backward Euler,
contact with bones and other muscles) is described in `muscle_cli.workflows.place`.
"""

from __future__ import annotations

import click

from muscle_cli.commands.options import (
    FilePath,
    common,
    config_type,
    log,
    max_steps_opt,
    overwrite_opt,
    preview_opt,
    report_opt,
    units_opt,
)
from muscle_cli.workflows.colliders import default_cache_dir
from muscle_cli.workflows.place import MATERIALS, PlaceConfig


def _type(name: str) -> click.ParamType:
    return config_type(PlaceConfig, name)


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("cage_path", metavar="CAGE.vtu", type=FilePath(dir_okay=False))
@click.option("--constraints", "constraints_path", required=True, type=FilePath(dir_okay=False),
              help="Constraints JSON (hard manipulators, soft, sliding).")
@click.option("-o", "--output", required=True, type=FilePath(dir_okay=False), help="Placed cage VTU.")
@click.option("--render-out", type=FilePath(dir_okay=False), default=None,
              help="The placed render mesh (OBJ, the input's faces/UVs/groups kept).")
@click.option("--bone", "bones", multiple=True, type=FilePath(dir_okay=False), help="Static bone surface (SDF). Repeatable.")
@click.option("--muscle", "muscles", multiple=True, type=FilePath(dir_okay=False),
              help="Another muscle's cage VTU, rigid here (a grid SDF of its render surface, or "
                   "--muscle-collider bvh). Repeatable.")
@click.option("--muscle-collider", type=click.Choice(["sdf", "bvh"]), default="sdf", show_default=True,
              help="How another muscle collides: sdf (a grid SDF like a bone's: smooth, Newton converges on "
                   "bumpy scan meshes) or bvh (the exact distance to its render surface).")
@click.option("--material", type=click.Choice(MATERIALS), default="stvk", show_default=True)
@click.option("--youngs", type=_type("youngs"), default=PlaceConfig.youngs, show_default=True, help="Young's modulus, Pa.")
@click.option("--poisson", type=_type("poisson"), default=PlaceConfig.poisson, show_default=True)
@click.option("--density", type=_type("density"), default=PlaceConfig.density, show_default=True, help="kg/m^3.")
@click.option("--dt", type=_type("dt"), default=PlaceConfig.dt, show_default=True, help="Time step, s.")
@click.option("--duration", type=_type("duration"), default=None,
              help="Simulated time, s (default: the last key, or the end of --contact-ramp if later, + --settle).")
@click.option("--steps", type=_type("steps"), default=None, help="Number of steps (instead of --duration).")
@click.option("--settle", default="0.25", show_default=True, metavar="S|auto",
              help="Time after the last key (or the end of --contact-ramp if later), s; auto: step on until the muscle "
                   "is at rest (--settle-tol), for at most --settle-max s.")
@click.option("--settle-max", type=_type("settle_max"), default=PlaceConfig.settle_max, show_default=True,
              help="With --settle auto: the most time to step after the last key, s.")
@click.option("--settle-tol", type=_type("settle_tol"), default=PlaceConfig.settle_tol, show_default=True,
              help="Motion that still counts as rest, relative to the bounding-box diagonal (the report's settled).")
@click.option("--fail-on-unsettled", is_flag=True, help="Exit 1 (nothing written) if the muscle is not at rest at the end.")
@click.option("--newton", type=int, default=10, show_default=True, help="Max Newton iterations per step (1: VEGA-linearised).")
@click.option("--tol", type=_type("tol"), default=PlaceConfig.tol, show_default=True,
              help="Newton stops when max|dx| < tol * (bounding-box diagonal) * dt / 1 s.")
@click.option("--damping-stiffness", type=_type("damping_stiffness"), default=PlaceConfig.damping_stiffness, show_default=True, help="Rayleigh beta, s.")
@click.option("--damping-mass", type=_type("damping_mass"), default=PlaceConfig.damping_mass, show_default=True, help="Rayleigh alpha, 1/s.")
@click.option("--mass", type=click.Choice(["lumped", "consistent"]), default="lumped", show_default=True)
@click.option("--quasistatic", is_flag=True, help="Drop inertia and damping (a sequence of equilibria).")
@click.option("--collision-offset", type=_type("collision_offset"), default=PlaceConfig.collision_offset, show_default=True, help="Offset hull delta, m.")
@click.option("--contact-stiffness", type=_type("contact_stiffness"), default=PlaceConfig.contact_stiffness, show_default=True, help="Penalty stiffness, N/m per render vertex.")
@click.option("--contact-damping", type=_type("contact_damping"), default=PlaceConfig.contact_damping, show_default=True,
              help="Contact damping, s (times the stiffness; 0.002 cost 1 unconverged step of 75 on the sample arm).")
@click.option("--contact-ramp", type=_type("contact_ramp"), default=PlaceConfig.contact_ramp, show_default=True,
              help="Render vertices that start inside a collider's offset hull are eased out to it over this time, s "
                   "(0: the full push at once).")
@click.option("--voxel", type=_type("voxel"), default=None, help="SDF voxel size, m (default: from each surface's size).")
@click.option("--sdf-cache", type=FilePath(file_okay=False), default=None,
              help="Folder of cached SDFs of bones and muscles (default: $XDG_CACHE_HOME/muscle_cli/sdf).")
@click.option("--name", "muscle_name", default=None,
              help="This muscle's name for the constraints' \"muscle\" keys (default: the cage file's stem).")
@click.option("--allow-inverted", is_flag=True,
              help="Write the result even if tets are inverted at the end (by default that is a failure, exit 1).")
@click.option("--fail-on-nonconvergence", is_flag=True, help="Exit 1 if any step did not converge.")
@click.option("--error-estimate", is_flag=True,
              help="Also estimate each step's local error by step doubling (two half steps from the same state; "
                   "2-3x the solve time): step_doubling_error per step in the report.")
@max_steps_opt
@units_opt
@overwrite_opt
@report_opt
@preview_opt
@common
def command(cage_path, constraints_path, output, render_out, bones, muscles, muscle_collider, material, youngs, poisson, density, dt,
            duration, steps, settle, settle_max, settle_tol, fail_on_unsettled, newton, tol, damping_stiffness, damping_mass,
            mass, quasistatic, collision_offset, contact_stiffness, contact_damping, contact_ramp, voxel, sdf_cache,
            muscle_name, allow_inverted, fail_on_nonconvergence, error_estimate, step_limit, units, overwrite,
            report_path, preview_path):
    """Place a muscle cage: manipulators drive its hard nodes, it deforms elastically and is
    pushed out of bones and other muscles.

    Writes the placed cage (points placed, point data `rest` the rest shape, its render sidecar)
    and, with --render-out, the placed render mesh.

    \b
    Examples:
      muscle place build/biceps.vtu --constraints sample_data/place_biceps.json \\
          --bone sample_data/humerus.obj --muscle build/brachialis.vtu \\
          -o build/biceps_placed.vtu --render-out build/biceps_placed.obj --preview build/place.png
    """
    from muscle_cli.workflows.place import run_place

    cfg = PlaceConfig(material=material, youngs=youngs, poisson=poisson, density=density, dt=dt, duration=duration,
                      steps=steps, settle=settle, settle_max=settle_max, settle_tol=settle_tol,
                      fail_on_unsettled=fail_on_unsettled, newton=newton, tol=tol,
                      damping_stiffness=damping_stiffness, damping_mass=damping_mass, mass=mass,
                      quasistatic=quasistatic, collision_offset=collision_offset,
                      contact_stiffness=contact_stiffness, contact_damping=contact_damping,
                      contact_ramp=contact_ramp, voxel=voxel, sdf_cache=sdf_cache or default_cache_dir(),
                      muscle_collider=muscle_collider, name=muscle_name, allow_inverted=allow_inverted,
                      fail_on_nonconvergence=fail_on_nonconvergence, error_estimate=error_estimate,
                      max_steps=step_limit, units=units)
    res = run_place(cage_path, constraints_path, cfg, bones, muscles, output=output, render_out=render_out,
                    report=report_path, preview=preview_path, overwrite=overwrite)
    click.echo(f"{output}: {res.summary}")
    for line in res.warnings:
        log.warning(line)
