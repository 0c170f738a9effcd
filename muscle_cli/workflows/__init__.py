"""The pipeline steps as functions on paths or in-memory objects (`muscle_cli.api` re-exports them).

Layering: commands (click adapters) -> workflows -> io, geometry, fem. A workflow takes a typed,
validated config (`muscle_cli.workflows.config`), raises `InputError`/`ComputeError`, logs through
the ``muscle_cli`` logger and writes files only through `muscle_cli.io.atomic.Outputs`.
"""
