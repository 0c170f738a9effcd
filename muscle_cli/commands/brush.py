"""`muscle brush`: not built yet (issue #6); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("brush", "muscle brush IN.obj -o OUT.obj --center X,Y,Z --radius R --amount M [--direction normal|X,Y,Z]",
                  "A deterministic displacement brush for scripted sculpt operations.", 6)
