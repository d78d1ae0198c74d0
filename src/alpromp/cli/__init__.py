"""The ``alpromp`` command line: ``alpromp experiment``, ``alpromp session``, ``alpromp sim``."""

from __future__ import annotations

import click

from alpromp import __version__


@click.group()
@click.version_option(__version__, prog_name="alpromp")
def main() -> None:
    """Active learning of Probabilistic Movement Primitives."""


def _register() -> None:
    """Attach the sub-command groups (each lives in its own module)."""
    import importlib

    for name in ("experiment", "session", "sim"):
        try:
            module = importlib.import_module(f"alpromp.cli.{name}")
        except ModuleNotFoundError as exc:  # pragma: no cover - only while a group is missing
            if exc.name != f"alpromp.cli.{name}":
                raise
            continue
        main.add_command(module.group)


_register()
