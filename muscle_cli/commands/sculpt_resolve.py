"""`muscle sculpt-resolve`: not built yet (issue #6); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("sculpt-resolve", "muscle sculpt-resolve BEFORE.obj AFTER.obj -o RESOLVED.obj --collider X.obj ... [--offset M]", "Stop sculpted vertices at the first hit along their motion.", 6)
