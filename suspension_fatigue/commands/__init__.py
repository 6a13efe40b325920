"""Subcommands of ``suspension-fatigue``; one module each (see :mod:`suspension_fatigue.cli`)."""
