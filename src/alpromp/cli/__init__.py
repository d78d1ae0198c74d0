"""The ``alpromp`` command line: ``alpromp experiment``, ``alpromp session``, ``alpromp sim``.

Each sub-command group lives in its own module and only wraps the Python API.
"""

from __future__ import annotations

import click

from alpromp import __version__
from alpromp.cli import experiment, session, sim


@click.group()
@click.version_option(__version__, prog_name="alpromp")
def main() -> None:
    """Active learning of Probabilistic Movement Primitives."""


for _module in (experiment, session, sim):
    main.add_command(_module.group)
