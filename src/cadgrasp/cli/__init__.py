"""CLI subcommands. Each module has ``register(subparsers)`` that adds its parser and sets ``run``."""
