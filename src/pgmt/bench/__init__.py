"""Benchmarks as commands: ``python -m pgmt.bench <subcommand> ...`` (see ``--help``)."""
