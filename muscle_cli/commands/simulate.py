"""`muscle simulate`: not built yet (issue #7); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("simulate", "muscle simulate CAGE.vtu [CAGE2.vtu ...] --constraints C.json --activation A.json|VALUE -o OUTDIR",
                  "Contraction with the transversely isotropic muscle material.", 7)
