"""Subcommand modules; see :mod:`gearbench.cli` for the protocol each follows."""
