"""rig up: the launcher without a scenario (see launcher.py)."""
from .launcher import add_arguments as _add_arguments
from .launcher import up as run  # noqa: F401


def add_arguments(parser) -> None:
    _add_arguments(parser, scenario=False)
