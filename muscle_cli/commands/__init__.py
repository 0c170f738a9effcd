"""Subcommands: one thin module each (parse options, call plain-array functions, write files)."""
