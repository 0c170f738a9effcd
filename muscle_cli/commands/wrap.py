"""`muscle wrap`: not built yet (issue #6); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("wrap", "muscle wrap CAGE.vtu --from S1.obj --to S2.obj -o NEWREST.vtu [--falloff M]", "Carry the cage's inner nodes and fibres to a new sculpted rest shape.", 6)
