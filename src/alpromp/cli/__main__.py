"""``python -m alpromp.cli``: the same as the ``alpromp`` command."""

from alpromp.cli import main

main()
