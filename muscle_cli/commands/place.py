"""`muscle place`: not built yet (issue #5); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("place", "muscle place CAGE.vtu --constraints C.json -o PLACED.vtu [--render-out PLACED.obj] [--bone B.obj ...] [--muscle OTHER.vtu ...]", "Physics-based placement against bones (SDF) and other muscles (BVH).", 5)
