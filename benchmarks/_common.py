"""Helpers shared by the benchmark modules (not a benchmark itself: run.py loads bench_*.py)."""

from __future__ import annotations


def muscle(*args) -> None:
    """Run ``muscle ARGS`` in this process (numba stays warm between runs); RuntimeError on a
    non-zero exit."""
    from muscle_cli.cli import main

    try:
        main([str(a) for a in args])
    except SystemExit as e:
        if e.code:
            raise RuntimeError(f"muscle {args[0]} exited {e.code}") from None
