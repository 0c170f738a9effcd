"""`muscle place CAGE.vtu --constraints C.json -o PLACED.vtu`: physics-based placement.

The paper's placement: hard-constrained nodes follow 6-DOF manipulators, implicit Backward
Euler with Rayleigh stiffness damping and no gravity, the surrounding objects rigid; collisions
of the embedded render vertices with bones and other muscles (grid SDFs, cached on disk; or the
BVH of the other muscles' render surfaces, `muscle_cli.workflows.colliders` says why not by
default) answered by penalty springs with an offset hull, implicitly.
Wiring only: the solver is `muscle_cli.fem.integrate`, contact `muscle_cli.fem.contact`.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import click
import numpy as np

from muscle_cli.commands.options import (FilePath, NONNEGATIVE, POISSON, POSITIVE, common, count_steps, log,
                                         max_steps_opt, overwrite_opt, preview_opt, report_opt, units_opt)
from muscle_cli.errors import ComputeError, InputError
from muscle_cli.fmt import significant

MATERIALS = ("stvk", "corotational", "fixed_corotated", "neohookean")


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "muscle_cli" / "sdf"


def other_surface(path: Path, units: str, units_from: str | None = None):
    """(V, T) of another muscle's render surface at its current pose; its file must be in
    ``units`` (a marker saying otherwise is an error naming --units, or ``units_from``)."""
    from muscle_cli.io.cage import boundary_faces
    from muscle_cli.io.meshes import read_cage_file

    c = read_cage_file(path, units, units_from)
    if c.render is not None:
        return c.render_points(), c.render.triangles
    return c.points, boundary_faces(c.tets)


def _depth(contact, x, k):
    """(k,) m: depth of each render vertex inside the colliders (0 when outside)."""
    if contact is None:
        return np.zeros(k)
    p = contact.points(x)
    d = np.zeros(len(p))
    for col in contact.colliders:
        phi, _ = col.phi_grad(p)
        d = np.maximum(d, -phi)
    return d


def tet_volume(x, tets) -> float:
    a = x[tets[:, 0]]
    return float(np.einsum("ij,ij->i", x[tets[:, 1]] - a, np.cross(x[tets[:, 2]] - a, x[tets[:, 3]] - a)).sum() / 6.0)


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
@click.option("--youngs", type=POSITIVE, default=50e3, show_default=True, help="Young's modulus, Pa.")
@click.option("--poisson", type=POISSON, default=0.45, show_default=True)
@click.option("--density", type=POSITIVE, default=1060.0, show_default=True, help="kg/m^3.")
@click.option("--dt", type=POSITIVE, default=0.01, show_default=True, help="Time step, s.")
@click.option("--duration", type=POSITIVE, default=None,
              help="Simulated time, s (default: the last key, or the end of --contact-ramp if later, + --settle).")
@click.option("--steps", type=click.IntRange(min=1), default=None, help="Number of steps (instead of --duration).")
@click.option("--settle", default="0.25", show_default=True, metavar="S|auto",
              help="Time after the last key (or the end of --contact-ramp if later), s; auto: step on until the muscle "
                   "is at rest (--settle-tol), for at most --settle-max s.")
@click.option("--settle-max", type=POSITIVE, default=20.0, show_default=True,
              help="With --settle auto: the most time to step after the last key, s.")
@click.option("--settle-tol", type=POSITIVE, default=1e-3, show_default=True,
              help="Motion that still counts as rest, relative to the bounding-box diagonal (the report's settled).")
@click.option("--fail-on-unsettled", is_flag=True, help="Exit 1 (nothing written) if the muscle is not at rest at the end.")
@click.option("--newton", type=int, default=10, show_default=True, help="Max Newton iterations per step (1: VEGA-linearised).")
@click.option("--tol", type=POSITIVE, default=1e-4, show_default=True,
              help="Newton stops when max|dx| < tol * (bounding-box diagonal) * dt / 1 s.")
@click.option("--damping-stiffness", type=NONNEGATIVE, default=0.01, show_default=True, help="Rayleigh beta, s.")
@click.option("--damping-mass", type=NONNEGATIVE, default=0.0, show_default=True, help="Rayleigh alpha, 1/s.")
@click.option("--mass", type=click.Choice(["lumped", "consistent"]), default="lumped", show_default=True)
@click.option("--quasistatic", is_flag=True, help="Drop inertia and damping (a sequence of equilibria).")
@click.option("--collision-offset", type=NONNEGATIVE, default=0.001, show_default=True, help="Offset hull delta, m.")
@click.option("--contact-stiffness", type=POSITIVE, default=2000.0, show_default=True, help="Penalty stiffness, N/m per render vertex.")
@click.option("--contact-damping", type=NONNEGATIVE, default=0.0, show_default=True,
              help="Contact damping, s (times the stiffness; 0.002 cost 1 unconverged step of 75 on the sample arm).")
@click.option("--contact-ramp", type=NONNEGATIVE, default=0.1, show_default=True,
              help="Render vertices that start inside a collider's offset hull are eased out to it over this time, s "
                   "(0: the full push at once).")
@click.option("--voxel", type=POSITIVE, default=None, help="SDF voxel size, m (default: from each surface's size).")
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
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.cage import Cage, render_sidecar, write_cage
    from muscle_cli.io.constraints import read_constraints
    from muscle_cli.io.meshes import read_cage_file, read_surface
    from muscle_cli.io.report import Report

    # every float option's range is its type's (FiniteFloat); what is left is how options combine
    if newton < 1:
        raise InputError(f"--newton {newton}: expected at least 1")
    if steps is not None and duration is not None:
        raise InputError("--steps and --duration: give one of them")
    if steps is not None and steps > step_limit:
        raise InputError(f"--steps {steps}: more than --max-steps {step_limit}; expected fewer steps (or raise --max-steps)")
    if duration is not None:
        count_steps(duration, dt, step_limit, "--duration")
    steps_given = steps
    settle_auto = str(settle).strip().lower() == "auto"
    if settle_auto:
        if steps is not None or duration is not None:
            raise InputError(f"--settle auto and {'--steps' if steps is not None else '--duration'}: give one of them "
                             "(auto decides when to stop)")
    else:
        raw = str(settle)
        try:
            settle = float(raw)
        except ValueError:
            settle = float("nan")
        if not (settle >= 0 and math.isfinite(settle)):
            raise InputError(f"--settle {raw}: expected a time in s (a number >= 0) or auto")

    inputs = [cage_path, constraints_path, *bones, *muscles]
    outs = Outputs(overwrite=overwrite, inputs=inputs + [str(render_sidecar(cage_path))])
    out_vtu = outs.add(output)
    out_side = outs.add(render_sidecar(output), option="--output (render sidecar)")
    out_obj = outs.add(render_out, option="--render-out")
    out_rep = outs.add(report_path, option="--report")
    out_png = outs.add(preview_path, option="--preview")

    rep = Report("place", units)
    cage = read_cage_file(cage_path, units)
    units_from = None if units else str(cage_path)  # without --units the cage's units are the run's
    units = rep["units"] = cage.units
    rep.input("cage", cage_path)
    cs = read_constraints(constraints_path)
    rep.input("constraints", constraints_path)
    name = muscle_name or Path(cage_path).stem
    named = sorted({c.muscle for c in cs.constraints if c.muscle is not None})
    if cs.constraints and not cs.for_muscle(name):
        raise InputError(f"{constraints_path}: no constraint applies to muscle {name!r} (the constraints name "
                         f"{', '.join(map(repr, named))}); pass --name to say which muscle {cage_path} is")
    from muscle_cli.fem.constraints import bind_constraints
    from muscle_cli.fem.terms import constraint_terms

    bc = bind_constraints(cs, cage.points, name, units)
    if len(bc.hard_nodes) == 0 and not quasistatic:
        log.warning("no hard constraint applies to %s: the muscle is free (only contacts move it)", name)

    # colliders: a grid SDF per bone and (by default) per other muscle; nothing the scene lacks
    from muscle_cli.workflows.colliders import placement_colliders

    bone_vt = []
    for b in bones:
        m = read_surface(b, units, what="bone")
        rep.input(f"bone:{Path(b).name}", b)
        bone_vt.append((b, m.vertices, m.triangles))
    muscle_vt = []
    for mpath in muscles:
        muscle_vt.append((mpath, *other_surface(Path(mpath), units, units_from)))
        rep.input(f"muscle:{Path(mpath).name}", mpath)
    built = placement_colliders(bone_vt, muscle_vt, offset=collision_offset, voxel=voxel,
                                cache=Path(sdf_cache) if sdf_cache else default_cache_dir(),
                                muscle_collider=muscle_collider)
    colliders, cnames, sdf_info = built.colliders, built.names, built.sdf
    for c in built.components:
        rep.component(c)

    from muscle_cli.fem.contact import ContactTerm
    from muscle_cli.fem.integrate import (ElementGroup, SettleWatch, Solver, SolverError, SolverOptions,
                                          check_outcome, run_figures, warn_outcome)
    from muscle_cli.fem.materials import element_params, material_id

    from muscle_cli.simulation import render_embedding

    etet, ew, _ = render_embedding(cage)
    render = cage.render
    if render is None and (out_obj is not None or out_png is not None):
        raise InputError(f"{cage_path}: no embedded render mesh (a bare cage), so --render-out/--preview have "
                         "nothing to write; run muscle tetra to embed one")
    X = cage.rest_points()
    terms = constraint_terms(bc)
    if terms:
        rep.component("constraints:" + "+".join(t.name for t in terms))
    contact = None
    # attachments: render vertices in a tet with a hard node do not collide with other muscles.
    # The manipulator holds them; where two muscles share an attachment (the biceps heads' common
    # tendon) their scans overlap there, and the contact could only fight the hard constraints.
    attached = np.zeros(len(etet), dtype=bool)
    if muscles and len(bc.hard_nodes):
        hard = np.zeros(cage.n_nodes, dtype=bool)
        hard[bc.hard_nodes] = True
        attached = hard[cage.tets[etet]].any(axis=1)
    if colliders:
        exclude = [None] * len(bones) + [attached] * len(muscles)
        contact = ContactTerm(cage.tets, etet, ew, colliders, collision_offset, contact_stiffness,
                              damping=contact_damping, h=dt, names=cnames, ramp=contact_ramp, x0=cage.points,
                              exclude=exclude)
        terms.append(contact)
        rep.component("contact")
    params = element_params(cage.n_tets, material, youngs, poisson)
    rep.component(f"fem:{material}")
    opts = SolverOptions(dt=dt, newton=newton, tol=tol, damping_stiffness=damping_stiffness,
                         damping_mass=damping_mass, mass=mass, quasistatic=quasistatic)
    solver = Solver(X, cage.tets, [ElementGroup(0, cage.n_tets, material_id(material), params)], density, opts,
                    hard_nodes=bc.hard_nodes, hard_targets=bc.hard_targets, terms=terms, x0=cage.points)
    last_key = max((k.time for g in bc.hard_groups + bc.soft_groups for k in g.keys), default=0.0)
    # after quiet_from nothing drives the muscle any more: the manipulators hold their last key
    # and the contacts that started inside their hull have been eased out to it
    ramping = contact is not None and any(si["vertices"] for si in contact.start_inside)
    quiet_from = max(last_key, contact_ramp if ramping else 0.0)
    quiet = f"the last key or the ramp's end ({quiet_from:g} s)"
    if settle_auto:
        max_steps = count_steps(quiet_from + settle_max, dt, step_limit, f"{quiet} plus --settle-max is")
    elif steps is None:
        total = (quiet_from + settle) if duration is None else duration
        steps = count_steps(total, dt, step_limit, f"{quiet} plus --settle is" if duration is None else "--duration")
    pen_before = contact.penetration(cage.points, "colliding") if contact else []
    # the muscle's own time scale for the settle criterion (SettleWatch), before the run
    t_freq = time.perf_counter()
    omega = float("nan") if quasistatic else solver.lowest_frequency()
    t_freq = time.perf_counter() - t_freq
    watch = SettleWatch(quiet_from=quiet_from, omega=omega, tol_m=settle_tol * solver.L, quasistatic=quasistatic, dt=dt)
    if settle_auto and not watch.can_settle:   # it could never be at rest: no point stepping on
        max_steps = max(1, int(math.ceil(quiet_from / dt - 1e-9)))

    stats = []
    t_run = time.perf_counter()
    try:
        for i in range(max_steps if settle_auto else steps):
            st = solver.step(estimate=error_estimate)
            stats.append(st)
            at_rest = watch.add(st)
            if log.isEnabledFor(10):
                log.debug("step %d t=%.3f s: %d its, converged %s, active contacts %d, max node speed %.3g m/s", i + 1,
                          st.time, st.iterations, st.converged, contact.active_count if contact else 0, st.max_speed)
            if settle_auto and at_rest:
                break
    except SolverError as e:  # the step's number, then the solver's time and measure
        total_s = f"at most {max_steps}" if settle_auto else f"{steps}"
        raise ComputeError(f"{cage_path}: step {len(stats) + 1} of {total_s}: {e}") from None
    run_s = time.perf_counter() - t_run
    if settle_auto:
        steps = len(stats)
    rest = watch.verdict()
    after_s = max(0.0, solver.t - quiet_from)
    rest_s = ("settled" if rest["settled"] else f"not settled: max speed {rest['max_node_speed_m_per_s']:.3g} m/s")
    if settle_auto:
        rest_s += (f" {after_s:.2f} s after the last key" + (" and the contact ramp" if quiet_from > last_key else "")
                   if rest["settled"] else f" after {after_s:.2f} s (--settle-max {settle_max:g} s)")
    x = solver.x
    hard_err = float(np.max(np.abs(x[bc.hard_nodes] - bc.hard_targets(solver.t)))) if len(bc.hard_nodes) else 0.0
    pen_after = contact.penetration(x, "colliding") if contact else []
    pen_att = dict(zip(cnames[len(bones):], contact.penetration(x, "excluded")[len(bones):])) if attached.any() else {}
    v0, v1 = tet_volume(X, cage.tets), tet_volume(x, cage.tets)
    unconverged = check_outcome(stats, steps, fail_on_nonconvergence=fail_on_nonconvergence,
                                allow_inverted=allow_inverted, where=str(cage_path))
    if fail_on_unsettled and not rest["settled"]:
        raise ComputeError(f"{cage_path}: not at rest at t={solver.t:.3g} s ({rest['reason']}); nothing written "
                           "(try --settle auto, a longer --settle or --settle-max, or --damping-mass)")
    placed = Cage(x, cage.tets, rest=X, fibre=cage.fibre, region=cage.region, embed_tet=cage.embed_tet,
                  embed_weights=cage.embed_weights, render=cage.render, point_data=cage.point_data,
                  cell_data=cage.cell_data)
    with outs:
        outs.write(out_vtu, lambda p: write_cage(p, placed, units))
        if cage.render is not None:
            outs.write(out_side, lambda p: p.write_text(cage.render.to_text(units)))
        if out_obj is not None:
            placed_render = render.copy_with(cage.render_points(x))
            outs.write(out_obj, lambda p: p.write_text(placed_render.to_text(units)))
        if out_png is not None:
            from muscle_cli.render import BELLY_PALE, BONE, place_preview

            scene = [(Path(b).stem, V, T, BONE) for b, V, T in bone_vt]
            scene += [(Path(m).stem, V, T, BELLY_PALE) for m, V, T in muscle_vt]
            d0, d1 = _depth(contact, cage.points, len(etet)), _depth(contact, x, len(etet))
            outs.write(out_png, lambda p: place_preview(p, cage.render_points(cage.points), cage.render_points(x),
                                                        render.triangles, d0, d1, scene, title=name))
            rep.component("preview")
        rep["scene"] = {"cage": str(cage_path), "tets": cage.n_tets, "nodes": cage.n_nodes,
                        "render_vertices": int(len(etet)), "hard_nodes": int(len(bc.hard_nodes)),
                        "soft_nodes": int(len(bc.soft_nodes)), "sliding_nodes": int(len(bc.slide_nodes)),
                        "constraints": bc.summary, "colliders": cnames, "sdf": sdf_info,
                        "attached_render_vertices": int(attached.sum())}
        rep["options"] = {"material": material, "youngs_pa": youngs, "poisson": poisson, "density": density,
                          "dt_s": dt, "newton": newton, "damping_stiffness_s": damping_stiffness,
                          "damping_mass_per_s": damping_mass, "mass": mass, "quasistatic": quasistatic,
                          "collision_offset_m": collision_offset, "muscle_collider": muscle_collider,
                          "contact_stiffness_n_per_m": contact_stiffness,
                          "contact_damping_s": contact_damping, "contact_ramp_s": contact_ramp,
                          "settle": "auto" if settle_auto else settle, "settle_max_s": settle_max,
                          "settle_tol": settle_tol, "linear_solver": solver.solver.method}
        rep.data.update(run_figures(stats, steps, run_s, error_estimate))
        rep["simulated_time_s"] = solver.t
        # at rest at the end? (SettleWatch states the criterion)
        rep["settled"] = rest["settled"]
        rep["max_node_speed_m_per_s"] = rest["max_node_speed_m_per_s"]
        rep["kinetic_energy_j"] = rest["kinetic_energy_j"]
        rep["max_node_speed_per_step_m_per_s"] = [st.max_speed for st in stats]
        mode = "auto" if settle_auto else ("duration" if duration is not None else "steps" if steps_given is not None
                                           else "time")
        settle_rep = {"mode": mode, "last_key_s": last_key, "quiet_from_s": quiet_from, "time_after_quiet_s": after_s,
                      "tolerance_relative": settle_tol, "frequency_time_s": t_freq}
        if mode == "time":
            settle_rep["requested_s"] = settle
        if settle_auto:
            settle_rep.update(max_s=settle_max, hit_bound=not rest["settled"])
        rep["settle"] = {**settle_rep, **rest}
        if contact is not None:
            rep["contact_ramp"] = {"ramp_s": contact_ramp, "start_inside": dict(zip(cnames, contact.start_inside))}
            if ramping:
                rep["contact_ramp"]["ends_s"] = contact_ramp
        rep["max_penetration_m"] = dict(zip(cnames, pen_after))
        rep["max_penetration_before_m"] = dict(zip(cnames, pen_before))
        if pen_att:   # the attachments, which do not collide with muscles
            rep["max_penetration_attachments_m"] = pen_att
        rep["volume_change"] = (v1 - v0) / v0
        rep["hard_node_error_m"] = hard_err
        for p in (out_vtu, out_side if cage.render is not None else None, out_obj, out_png):
            if p is not None:
                rep.output(p)
        if out_rep is not None:
            outs.write(out_rep, lambda p: p.write_text(rep.to_text()))
        outs.commit()
    pen_s = ", ".join(f"{n} {b * 1e3:.2f} -> {a * 1e3:.2f} mm" for n, b, a in zip(cnames, pen_before, pen_after))
    if pen_att:
        pen_s += (f" (attachments, {int(attached.sum())} render vertices not collided with muscles: "
                  + ", ".join(f"{n} {a * 1e3:.2f} mm" for n, a in pen_att.items()) + ")")
    click.echo(f"{output}: {steps} steps in {run_s:.2f} s ({significant(steps / max(run_s, 1e-9))} steps/s); "
               f"volume change {100 * (v1 - v0) / v0:+.2f} %; inverted tets {rep['inverted_tets']}; "
               f"penetration {pen_s or 'no colliders'}; "
               f"{'all steps converged' if not unconverged else f'{len(unconverged)} steps did not converge'}"
               f"; {rest_s}")
    warn_outcome(log, unconverged, steps, rep["inverted_tets"])
    if not rest["settled"]:
        log.warning("the muscle is not at rest at the end: %s (see the report's settle; --settle auto steps on until "
                    "it is, --damping-mass settles it sooner)", rest["reason"])
