"""`muscle study`: not built yet (issue #9); its help shows the planned usage."""

from muscle_cli.commands.planned import planned

command = planned("study", "muscle study ... --sweep dt=0.04,0.02 --sweep newton=1,2,5", "Error against run time over solver settings.", 9)
