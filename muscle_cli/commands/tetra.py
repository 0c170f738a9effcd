"""`muscle tetra`: not built yet (issue #4); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("tetra", "muscle tetra SURFACE.obj -o CAGE.vtu [--target-tets N] [--render RENDER.obj] [--origin SEL --insertion SEL] [--tendon-fraction F]", "Tet cage, embedded render mesh, fibre field and tendon/belly regions from a surface.", 4)
