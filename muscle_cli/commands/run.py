"""`muscle run`: not built yet (issue #8); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("run", "muscle run SPEC.yaml [--validate] [--dry-run] [--set TAG.OPTION=VALUE ...] [-j N]", "Run a validated YAML pipeline of steps.", 8)
