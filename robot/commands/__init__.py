"""Sub-commands of ``soccerbot``; see :mod:`robot.cli`."""
