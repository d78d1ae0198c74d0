"""The ``alpromp`` command line: ``alpromp experiment``, ``alpromp session``, ``alpromp sim``.

Each sub-command group lives in its own module and only wraps the Python API.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import click

from alpromp import __version__
from alpromp.cli import experiment, session, sim


def load_plugin(name: str) -> None:
    """Import ``name``, a module name or a ``.py`` file: your own context types, strategies or
    learner classes register themselves when it runs (a session file never chooses code to run;
    you do, here).

    Raises
    ------
    click.ClickException
        If it cannot be found or fails on import, naming it.
    """
    try:
        if name.endswith(".py"):
            path = Path(name).expanduser().resolve()
            if not path.is_file():
                raise click.ClickException(f"--plugin {name}: no such file")
            key = f"alpromp_plugin_{path.stem}_{abs(hash(str(path))):x}"
            if key in sys.modules:  # loaded once per process, as an imported module is
                return
            spec = importlib.util.spec_from_file_location(key, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[key] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[key]
                raise
        else:
            importlib.import_module(name)
    except click.ClickException:
        raise
    except Exception as exc:
        raise click.ClickException(f"--plugin {name}: {type(exc).__name__}: {exc}") from None


@click.group()
@click.version_option(__version__, prog_name="alpromp")
@click.option(
    "--plugin",
    "plugins",
    multiple=True,
    envvar="ALPROMP_PLUGINS",
    metavar="MODULE|FILE.py",
    help="Import your own code first (repeatable; also ALPROMP_PLUGINS, separated by spaces): "
    "a module or .py file that registers context types, strategies or learners.",
)
def main(plugins: tuple[str, ...]) -> None:
    """Active learning of Probabilistic Movement Primitives."""
    for name in plugins:
        load_plugin(name)


for _module in (experiment, session, sim):
    main.add_command(_module.group)
