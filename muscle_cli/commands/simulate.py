"""`muscle simulate CAGE.vtu [CAGE2.vtu ...] --constraints C.json --activation A.json|VALUE -o OUTDIR`.

Contraction of one or more muscles in one implicit solve: the transversely isotropic muscle
material on each cage's fibre field (tendon elements stiffer and passive), hard/soft/sliding
constraints, fascia ties between muscles, contact with bones (grid SDFs, keyed bones moving
rigidly) and between the muscles (BVH). Wiring only: the scene is `muscle_cli.simulation`, the
solver `muscle_cli.fem.integrate`, the frame files `muscle_cli.io.frames`.
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import click
import numpy as np

from muscle_cli.commands.options import (
    NONNEGATIVE,
    POISSON,
    POSITIVE,
    FilePath,
    common,
    count_steps,
    log,
    max_steps_opt,
    overwrite_opt,
    preview_opt,
    report_opt,
    units_opt,
)
from muscle_cli.errors import ComputeError, InputError
from muscle_cli.fmt import significant

MATERIALS = ("muscle", "stvk", "corotational", "fixed_corotated", "neohookean")


def _per_muscle(values, names, option, parse, default):
    """``VALUE`` for every muscle or ``NAME=VALUE`` for one (repeatable) -> {name: parsed};
    muscles not named take ``default`` (a string, parsed like the values)."""
    out = {n: None for n in names}
    every = None
    for v in values:
        key, sep, val = v.partition("=")
        if sep:
            if key not in names:
                raise InputError(f"{option} {v}: {key!r} is not a muscle of this run (muscles: {', '.join(names)})")
            if out[key] is not None:
                raise InputError(f"{option} {v}: muscle {key!r} given twice")
            out[key] = parse(val, f"{option} {v}")
        else:
            if every is not None:
                raise InputError(f"{option} {v}: a value for every muscle given twice; use NAME=VALUE for one muscle")
            every = parse(v, f"{option} {v}")
    fallback = every if every is not None else parse(default, option)
    return {n: (fallback if out[n] is None else out[n]) for n in names}


def _parse_material(v, where):
    key = v.strip().lower().replace("-", "_")
    if key == "neo_hookean":
        key = "neohookean"
    if key not in MATERIALS:
        raise InputError(f"{where}: unknown material {v!r}; expected one of {', '.join(MATERIALS)}")
    return key


def _parse_activation(v, where):
    from muscle_cli.io.activation import read_activation

    return read_activation(v)


def _plan_frames(cs, act, duration, dt, fps, step_limit):
    """(duration s, steps, frame step indices) of the run, refused before any mesh is read when
    over --max-steps: the duration is --duration or the last key of the activations, constraints
    and bones."""
    from muscle_cli.simulation import frame_steps, last_key_time

    what = "--duration" if duration is not None else "the last key is"
    if duration is None:
        duration = last_key_time(cs, list(act.values()))
        if duration <= 0:
            raise InputError("nothing is keyed (activation, constraints, bones); give --duration in s")
    count_steps(duration, dt, step_limit, what)
    if duration * fps > step_limit:
        raise InputError(f"{what} {duration:g} s: at --fps {fps:g} that is {duration * fps:.3g} frames, more than "
                         f"--max-steps {step_limit}; expected a lower --fps (or raise --max-steps)")
    return (duration, *frame_steps(duration, dt, fps))


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("cages", metavar="CAGE.vtu [CAGE2.vtu ...]", nargs=-1, required=True, type=FilePath(dir_okay=False))
@click.option("--name", "cage_names", multiple=True,
              help="Muscle name of each CAGE in order, for the constraints' \"muscle\"/\"to\" keys (default: the file stems). Repeatable.")
@click.option("--constraints", "constraints_path", type=FilePath(dir_okay=False), default=None,
              help="Constraints JSON (hard, soft, sliding; bone keys; fascia ties between muscles).")
@click.option("--activation", "activations", multiple=True,
              help="Activation curve JSON or a constant in [0, 1]; NAME=... for one muscle. Repeatable. Default 0.")
@click.option("-o", "--output", required=True, type=FilePath(file_okay=False),
              help="Output folder: NAME.pvd + NAME/NAME.####.vtu and .obj frames, report.json.")
@click.option("--material", "materials", multiple=True,
              help=f"{'|'.join(MATERIALS)}; NAME=... for one muscle. Repeatable. Default muscle.")
@click.option("--youngs", type=POSITIVE, default=50e3, show_default=True, help="Young's modulus of the belly, Pa.")
@click.option("--tendon-youngs", type=POSITIVE, default=1e7, show_default=True,
              help="Young's modulus of the tendon region, Pa (stiff: a tendon is far thinner than the belly it carries).")
@click.option("--sigma-max", type=NONNEGATIVE, default=1e5, show_default=True, help="Maximum isometric fibre stress, Pa.")
@click.option("--poisson", type=POISSON, default=0.48, show_default=True,
              help="Poisson's ratio (0.48: muscle keeps its volume within ~3 %% under full activation).")
@click.option("--density", type=POSITIVE, default=1060.0, show_default=True, help="kg/m^3.")
@click.option("--dt", type=POSITIVE, default=0.01, show_default=True, help="Time step, s.")
@click.option("--duration", type=POSITIVE, default=None, help="Simulated time, s (default: the last key of the activation, constraints and bones).")
@click.option("--fps", type=POSITIVE, default=24.0, show_default=True, help="Output frames per second (the nearest step is written).")
@click.option("--newton", type=int, default=10, show_default=True, help="Max Newton iterations per step.")
@click.option("--tol", type=POSITIVE, default=1e-4, show_default=True,
              help="Newton stops when max|dx| < tol * (bounding-box diagonal) * dt / 1 s.")
@click.option("--quasistatic", is_flag=True, help="Drop inertia and damping (a sequence of equilibria).")
@click.option("--damping-stiffness", type=NONNEGATIVE, default=0.01, show_default=True, help="Rayleigh beta, s.")
@click.option("--damping-mass", type=NONNEGATIVE, default=0.0, show_default=True, help="Rayleigh alpha, 1/s.")
@click.option("--bone", "bones", multiple=True, type=FilePath(dir_okay=False),
              help="Bone surface (SDF); keyed by the constraints file's \"bones\" entry of its file stem. Repeatable.")
@click.option("--collision-offset", type=NONNEGATIVE, default=0.001, show_default=True, help="Offset hull delta, m.")
@click.option("--contact-stiffness", type=POSITIVE, default=2000.0, show_default=True, help="Penalty stiffness, N/m per render vertex.")
@click.option("--contact-damping", type=NONNEGATIVE, default=0.0, show_default=True, help="Contact damping, s.")
@click.option("--muscle-collisions/--no-muscle-collisions", default=True, show_default=True,
              help="Collide the muscles with each other (BVH of each render surface, refitted per step).")
@click.option("--voxel", type=POSITIVE, default=None, help="SDF voxel size, m (default: from the bone size).")
@click.option("--sdf-cache", type=FilePath(file_okay=False), default=None,
              help="Folder of cached bone SDFs (default: $XDG_CACHE_HOME/muscle_cli/sdf).")
@click.option("--usd", "usd_path", type=FilePath(dir_okay=False), default=None,
              help="Also write a USD cache (.usdc/.usda) of the render meshes and bones (needs usd-core).")
@click.option("--plot", "plot_path", type=FilePath(dir_okay=False), default=None,
              help="PNG plot of activation, volume change and fibre stretch against time.")
@click.option("--allow-inverted", is_flag=True,
              help="Write the result even if tets are inverted at the end (by default that is a failure, exit 1).")
@click.option("--fail-on-nonconvergence", is_flag=True, help="Exit 1 (writing nothing) if any step did not converge.")
@click.option("--error-estimate", is_flag=True,
              help="Also estimate each step's local error by step doubling (two half steps from the same state; "
                   "2-3x the solve time): step_doubling_error per step in the report.")
@max_steps_opt
@units_opt
@overwrite_opt
@report_opt
@preview_opt
@common
def command(cages, cage_names, constraints_path, activations, output, materials, youngs, tendon_youngs, sigma_max, poisson,
            density, dt, duration, fps, newton, tol, quasistatic, damping_stiffness, damping_mass, bones,
            collision_offset, contact_stiffness, contact_damping, muscle_collisions, voxel, sdf_cache, usd_path,
            plot_path, allow_inverted, fail_on_nonconvergence, error_estimate, step_limit, units, overwrite, report_path,
            preview_path):
    """Simulate the contraction of one or more muscles in one solve.

    Each CAGE's current points are its rest shape (a placed or wrapped cage starts unstressed).
    Muscles are named by their file stems (or --name), as in the constraints' "muscle" keys. --preview
    writes a contact sheet of frames. The report (always OUTDIR/report.json, and --report)
    gives per frame the volume change per muscle, the max penetration, Newton statistics and
    the energy.

    \b
    Examples:
      muscle simulate build/biceps.vtu --constraints sample_data/simulate_arm.json \\
          --activation sample_data/activation.json -o build/sim --bone sample_data/humerus.obj
      muscle simulate biceps_rest.vtu brachialis.vtu --constraints arm.json \\
          --activation biceps=activation.json --activation brachialis=0.5 \\
          --bone humerus.obj --bone forearm.obj -o sim --usd sim.usdc --preview sheet.png
    """
    from muscle_cli.io.atomic import OutputDir, Outputs
    from muscle_cli.io.constraints import read_constraints
    from muscle_cli.io.meshes import read_cage_file, read_surface
    from muscle_cli.io.report import Report
    from muscle_cli.simulation import (
        Body,
        BoneBody,
        build_scene,
        element_fields,
        element_groups,
        render_embedding,
        volume,
    )

    # every float option's range is its type's (FiniteFloat); what is left is how options combine
    if newton < 1:
        raise InputError(f"--newton {newton}: expected at least 1")
    if cage_names and len(cage_names) != len(cages):
        raise InputError(f"--name given {len(cage_names)} times for {len(cages)} cages; expected one name per cage, in order")
    for n in cage_names:
        _check_name(n)
    names = list(cage_names) if cage_names else [Path(c).stem for c in cages]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"two cages are named {dup!r} (muscles are named by their file stems); give --name for each")

    rep = Report("simulate", units)
    cs = read_constraints(constraints_path) if constraints_path else None
    act = _per_muscle(activations, names, "--activation", _parse_activation, "0")
    mats = _per_muscle(materials, names, "--material", _parse_material, "muscle")
    inputs = [*cages, *bones] + ([constraints_path] if constraints_path else []) + \
             [a.source for a in act.values() if a.source and not a.source.startswith("constant")]
    if cs is not None:
        inputs += [str(p) for p in cs.files()]
    outdir = OutputDir(output, overwrite=overwrite, inputs=inputs, command="simulate")
    ext = Outputs(overwrite=overwrite, inputs=inputs)   # the files given outside the folder
    extra = {}
    for opt, p in (("--report", report_path), ("--preview", preview_path), ("--plot", plot_path), ("--usd", usd_path)):
        if p is not None and outdir.inside(p) is None:
            ext.add(p, option=opt)
        extra[opt] = p
    if usd_path is not None and Path(usd_path).suffix.lower() not in (".usd", ".usdc", ".usda"):
        raise InputError(f"--usd {usd_path}: expected a .usdc, .usda or .usd file")
    if usd_path is not None:
        try:
            import pxr  # noqa: F401
        except ImportError:
            raise InputError("--usd: needs the usd-core package (pip install usd-core)") from None

    duration, steps, frames = _plan_frames(cs, act, duration, dt, fps, step_limit)

    # muscles
    bodies = []
    units_from = None  # without --units the first cage's units are the run's, and the others must agree
    for path, name in zip(cages, names):
        cage = read_cage_file(path, units, units_from)
        if units is None:
            units_from, units = str(path), cage.units
        rep.input(f"cage:{name}", path)
        from muscle_cli.io.cage import tet_signed_volumes

        vol = tet_signed_volumes(cage.points, cage.tets)   # the current shape is simulate's rest shape
        if not np.all(vol > 0):
            bad = np.flatnonzero(~(vol > 0))
            raise InputError(f"{path}: {len(bad)} of {len(vol)} tets have non-positive rest volume in the current "
                             f"shape, which simulate takes as the rest shape (first is tet {int(bad[0])}, "
                             f"{vol[bad[0]]:.3e} m^3); simulate the cage's rest shape, or re-place it")
        if mats[name] == "muscle" and cage.fibre is None:
            raise InputError(f"{path}: no fibre field (cell data 'fibre'), which the muscle material needs; run "
                             "muscle tetra on it, or pass --material " + f"{name}=stvk")
        etet, ew, rtri = render_embedding(cage)
        bodies.append(Body(name, Path(path), cage, cage.points.copy(), mats[name], act[name], etet, ew, rtri))
    rep["units"] = units
    if cs is not None:
        rep.input("constraints", constraints_path)
        named = {c.muscle for c in cs.constraints if c.muscle is not None}
        if named and not (named & set(names)):
            raise InputError(f"{constraints_path}: no constraint applies to the muscles {', '.join(map(repr, names))} "
                             f"(the constraints name {', '.join(map(repr, sorted(named)))}); muscles are named by their cage files' stems")
        for c in cs.constraints:
            if c.to is not None and c.to not in names and (c.muscle is None or c.muscle in names):
                log.warning("%s: %s ties to muscle %r, which is not in this run: ignored", constraints_path, c.name, c.to)
        cs.constraints = [c for c in cs.constraints if c.to is None or (c.to in names and (c.muscle is None or c.muscle in names))]
    for a in act.values():
        if a.source and not a.source.startswith("constant"):
            rep.input(f"activation:{Path(a.source).name}", a.source)

    # bones
    bone_bodies = []
    sdf_info = []
    if bones:
        from muscle_cli.commands.place import default_cache_dir  # one SDF cache for place and simulate
        from muscle_cli.fem.colliders import SDFCollider
        from muscle_cli.geometry.sdf import default_voxel
        from muscle_cli.workflows.sdf_cache import load_or_build

        cache = Path(sdf_cache) if sdf_cache else default_cache_dir()
        for b in bones:
            m = read_surface(b, units, what="bone")
            rep.input(f"bone:{Path(b).name}", b)
            stem = Path(b).stem
            motion = cs.bones.get(stem) if cs is not None else None
            vox = voxel if voxel else default_voxel(m.vertices)
            t0 = time.perf_counter()
            sdf, hit = load_or_build(m.vertices, m.triangles, vox, 4 * vox + 2 * collision_offset, cache)
            sdf_info.append({"bone": str(b), "voxel_m": vox, "shape": list(sdf.shape), "cache_hit": bool(hit),
                             "moving": motion is not None, "time_s": time.perf_counter() - t0})
            col = SDFCollider(sdf, motion.keys if motion else None, motion.pivot if motion else None)
            bone_bodies.append(BoneBody(stem, Path(b), m.vertices, m.triangles, col, motion))
    if cs is not None:
        given = {bb.name for bb in bone_bodies}
        for bname in cs.bones:
            if bname not in given:
                log.warning("%s: bone %r is keyed but no --bone %s.obj was given: constraints follow it, nothing collides with it",
                            constraints_path, bname, bname)

    scene = build_scene(bodies, bone_bodies, cs, units=units, offset=collision_offset, stiffness=contact_stiffness,
                        damping=contact_damping, dt=dt, muscle_collisions=muscle_collisions)
    if len(scene.hard_nodes) == 0 and not quasistatic:
        log.warning("no hard constraint applies: the muscles are free")
    groups = element_groups(scene, youngs=youngs, tendon_youngs=tendon_youngs, poisson=poisson, sigma_max=sigma_max)
    from muscle_cli.fem.integrate import Solver, SolverError, SolverOptions, check_outcome, run_figures, warn_outcome

    opts = SolverOptions(dt=dt, newton=newton, tol=tol, damping_stiffness=damping_stiffness,
                         damping_mass=damping_mass, quasistatic=quasistatic)
    solver = Solver(scene.X, scene.tets, groups, density, opts, hard_nodes=scene.hard_nodes,
                    hard_targets=scene.hard_targets, terms=scene.terms, couplings=scene.couplings)
    components = ["fem:" + "+".join(sorted({b.material for b in bodies}))] + scene.components
    if any(b.material == "muscle" for b in bodies):
        components.append("fibres")
    for c in components:
        rep.component(c)

    vol0 = [volume(scene.X, scene.tets[b.tet_off:b.tet_off + b.cage.n_tets]) for b in bodies]

    def penetration(x):
        out = {}
        for b, ct in zip(bodies, scene.contacts):
            if ct is not None:
                out[b.name] = dict(zip(ct.names, ct.penetration(x)))
        return out

    def frame_record(x, t, st):
        rec = {"time_s": t, "volume_change": {}, "fibre_stretch": {}, "activation": {}}
        fields = []
        for b, g, v0 in zip(bodies, groups, vol0):
            T = scene.tets[b.tet_off:b.tet_off + b.cage.n_tets]
            rec["volume_change"][b.name] = volume(x, T) / v0 - 1.0
            a, lam, vm = element_fields(x, scene.X, scene.tets, g, t)
            fields.append((a, lam, vm))
            rec["activation"][b.name] = float(a[0]) if len(a) else 0.0
            if b.material == "muscle":
                region = b.cage.region if b.cage.region is not None else np.zeros(len(lam), dtype=np.int64)
                belly, tendon = lam[region == 0], lam[region == 1]
                rec["fibre_stretch"][b.name] = {
                    "belly_mean": float(belly.mean()) if len(belly) else None,
                    "belly_min": float(belly.min()) if len(belly) else None,
                    "tendon_mean": float(tendon.mean()) if len(tendon) else None,
                    "tendon_max": float(tendon.max()) if len(tendon) else None}
        rec["max_penetration_m"] = penetration(x)
        if st is not None:
            rec.update(newton_iterations=st.iterations, converged=st.converged, substeps=st.substeps,
                       residual_n=st.residual, step_error_indicator=st.step_norm, energy_j=st.elastic_energy + st.kinetic_energy,
                       inverted_tets=st.inverted)
            if error_estimate:
                rec["step_doubling_error"] = st.step_doubling
        return rec, fields

    # run
    snapshots = []          # (frame index, step, t, x copy, per-body fields, record)
    stats = []
    rec0, f0 = frame_record(solver.x, 0.0, None)
    snapshots.append((0, 0.0, solver.x.copy(), f0, rec0))
    t_run = time.perf_counter()
    fset = set(frames)
    try:
        for i in range(1, steps + 1):
            st = solver.step(estimate=error_estimate)
            stats.append(st)
            if log.isEnabledFor(10):
                log.debug("step %d t=%.3f s: %d its, converged %s", i, st.time, st.iterations, st.converged)
            if i in fset:
                rec, fl = frame_record(solver.x, solver.t, st)
                snapshots.append((i, solver.t, solver.x.copy(), fl, rec))
    except SolverError as e:  # the step's number, then the solver's time and measure
        raise ComputeError(f"{', '.join(cages)}: step {len(stats) + 1} of {steps}: {e}") from None
    run_s = time.perf_counter() - t_run
    unconverged = check_outcome(stats, steps, fail_on_nonconvergence=fail_on_nonconvergence,
                                allow_inverted=allow_inverted)
    x = solver.x
    hard_err = float(np.max(np.abs(x[scene.hard_nodes] - scene.hard_targets(solver.t)))) if len(scene.hard_nodes) else 0.0

    # outputs
    from muscle_cli.io.frames import frame_name, pvd_text, write_frame_vtu

    def bone_matrix(bb, t):
        M = np.eye(4)
        if bb.motion is not None:
            from muscle_cli.io.constraints import manipulator_pose

            R, T = manipulator_pose(bb.motion.keys, t)
            M[:3, :3] = R
            M[:3, 3] = bb.motion.pivot + T - R @ bb.motion.pivot
        return M

    t_out = time.perf_counter()
    with outdir:
        for b, _g in zip(bodies, groups):
            entries = []
            T = b.cage.tets
            for fi, (_step, t, xs, fl, _) in enumerate(snapshots):
                a, lam, vm = fl[bodies.index(b)]
                xb = xs[b.node_off:b.node_off + len(b.X)]
                cd = {"activation": a, "stress_vm": vm}
                if b.cage.fibre is not None:
                    cd["fibre"] = b.cage.fibre
                if b.cage.region is not None:
                    cd["region"] = b.cage.region.astype(np.int32)
                if b.material == "muscle":
                    cd["fibre_stretch"] = lam
                rel = frame_name(b.name, fi, "vtu")
                write_frame_vtu(outdir.file(rel), xb, T, b.X, cd, units)
                entries.append((t, rel))
                if b.cage.render is not None:
                    outdir.file(frame_name(b.name, fi, "obj")).write_text(
                        b.cage.render.copy_with(b.cage.render_points(xb)).to_text(units), encoding="utf-8",
                        errors="surrogateescape")
            outdir.file(f"{b.name}.pvd").write_text(pvd_text(entries))

        def atomic(opt, write):
            p = extra[opt]
            if p is None:
                return
            rel = outdir.inside(p)
            if rel is not None:
                write(outdir.file(rel))
            else:
                ext.write(Path(p), write)

        with ext:
            if usd_path is not None:
                from muscle_cli.io.frames import write_usd

                mus = []
                for b in bodies:
                    if b.cage.render is not None:
                        r = b.cage.render
                        counts, idx = np.diff(r.face_offsets), r.face_vertices
                        pts = [b.cage.render_points(xs[b.node_off:b.node_off + len(b.X)]) for _, _, xs, _, _ in snapshots]
                    else:
                        counts, idx = np.full(len(b.rtri), 3), b.rtri.ravel()
                        pts = [np.einsum("kj,kjd->kd", b.ew, xs[b.node_off:][b.cage.tets[b.etet]]) for _, _, xs, _, _ in snapshots]
                    mus.append((b.name, counts, idx, pts))
                bns = [(bb.name, bb.V, np.full(len(bb.T), 3), bb.T.ravel(),
                        [bone_matrix(bb, t) for _, t, _, _, _ in snapshots] if bb.motion is not None else None)
                       for bb in bone_bodies]
                atomic("--usd", lambda p: write_usd(p, fps, mus, bns, units))
                rep.component("usd")
            if preview_path is not None:
                from muscle_cli.render import simulate_sheet

                sel = _sheet_frames(len(snapshots))
                muscles_f = []
                for fi in sel:
                    step, t, xs, fl, rec = snapshots[fi]
                    items = []
                    for b in bodies:
                        xb = xs[b.node_off:b.node_off + len(b.X)]
                        if b.cage.render is not None:
                            V, F = b.cage.render_points(xb), b.cage.render.triangles
                        else:
                            V, F = np.einsum("kj,kjd->kd", b.ew, xb[b.cage.tets[b.etet]]), b.rtri
                        a = rec["activation"][b.name]
                        items.append((b.name, V, F, a))
                    bone_items = []
                    for bb in bone_bodies:
                        M = bone_matrix(bb, t)
                        bone_items.append((bb.name, bb.V @ M[:3, :3].T + M[:3, 3], bb.T))
                    muscles_f.append((t, items, bone_items))
                atomic("--preview", lambda p: simulate_sheet(p, muscles_f, title=", ".join(names)))
                rep.component("preview")
            if plot_path is not None:
                from muscle_cli.render import simulate_plot

                atomic("--plot", lambda p: simulate_plot(p, [s[4] for s in snapshots], names))
                rep.component("plot")

            # report
            records = [s[4] for s in snapshots]
            pen = penetration(x)
            rep["scene"] = {"muscles": [{"name": b.name, "cage": str(b.path), "tets": b.cage.n_tets, "nodes": len(b.X),
                                         "render_vertices": int(len(b.etet)), "material": b.material,
                                         "activation": b.activation.source} for b in bodies],
                            "bones": [{"name": bb.name, "mesh": str(bb.path), "moving": bb.motion is not None} for bb in bone_bodies],
                            "hard_nodes": int(len(scene.hard_nodes)),
                            "attachment_vertices_without_bone_contact": scene.attached_vertices,
                            "constraints": [dict(s, muscle=b.name) for b, bc in zip(bodies, scene.bound) for s in bc.summary],
                            "fascia": scene.ties.summary if scene.ties is not None else [], "sdf": sdf_info}
            rep["options"] = {"youngs_pa": youngs, "tendon_youngs_pa": tendon_youngs, "sigma_max_pa": sigma_max,
                              "poisson": poisson, "density": density, "dt_s": dt, "duration_s": duration, "fps": fps,
                              "newton": newton, "tol": tol, "quasistatic": quasistatic,
                              "damping_stiffness_s": damping_stiffness, "damping_mass_per_s": damping_mass,
                              "collision_offset_m": collision_offset, "contact_stiffness_n_per_m": contact_stiffness,
                              "contact_damping_s": contact_damping, "muscle_collisions": muscle_collisions,
                              "linear_solver": solver.solver.method}
            rep.data.update(run_figures(stats, steps, run_s, error_estimate))
            rep["frames"] = len(snapshots)
            rep["simulated_time_s"] = solver.t
            rep["max_penetration_m"] = pen
            rep["volume_change"] = {b.name: records[-1]["volume_change"][b.name] for b in bodies}
            rep["max_abs_volume_change"] = max(abs(r["volume_change"][b.name]) for r in records for b in bodies)
            rep["hard_node_error_m"] = hard_err
            rep["per_frame"] = records
            rep.output(output)
            for opt in ("--usd", "--preview", "--plot"):
                if extra[opt] is not None and outdir.inside(extra[opt]) is None:
                    rep.output(extra[opt])
            rep["output_time_s"] = time.perf_counter() - t_out
            text = rep.to_text()
            outdir.file("report.json").write_text(text)
            if report_path is not None:
                atomic("--report", lambda p: p.write_text(text))
            outdir.commit()
            ext.commit()
    vc = ", ".join(f"{n} {100 * v:+.2f} %" for n, v in rep["volume_change"].items())
    pen_s = "; ".join(f"{m}: " + ", ".join(f"{c} {d * 1e3:.2f} mm" for c, d in cols.items()) for m, cols in pen.items())
    click.echo(f"{output}: {steps} steps, {len(snapshots)} frames in {run_s:.2f} s ({significant(steps / max(run_s, 1e-9))} steps/s); "
               f"volume change {vc}; inverted tets {rep['inverted_tets']}; "
               f"penetration {pen_s or 'no colliders'}; "
               f"{'all steps converged' if not unconverged else f'{len(unconverged)} steps did not converge'}")
    warn_outcome(log, unconverged, steps, rep["inverted_tets"])


NAME_RE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")


def _check_name(name: str) -> None:
    """A muscle name is a file name inside the output folder (NAME.pvd, NAME/NAME.####.vtu): a
    plain identifier, never a path."""
    if not NAME_RE.fullmatch(name):
        raise InputError(f"--name {name!r}: expected a plain name (letters, digits, _, - and ., not starting with .), "
                         "not a path: it names NAME.pvd and the NAME/ frames folder inside the output folder")


def _sheet_frames(n: int, k: int = 6) -> list[int]:
    """Up to k frame indices spread over n frames, first and last included."""
    if n <= k:
        return list(range(n))
    return sorted({int(round(i * (n - 1) / (k - 1))) for i in range(k)})
