"""``python -m muscle_cli`` is the same as the ``muscle`` command."""

from muscle_cli.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through subprocess in tests
    main()
