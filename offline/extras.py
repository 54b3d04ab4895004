"""Optional dependencies of the builder's commands: a clear error where one is not installed.

The serving install (requirements/runtime.txt, the image) leaves out the ``report`` extra
(matplotlib): figures are drawn only by ``offline report``, ``offline solve --plot`` and
:func:`offline.physics.render_grasp`, each of which imports matplotlib inside the function, so
serving and building never load it.
"""

from __future__ import annotations

import importlib.util


class MissingExtra(ImportError):
    """A command needs a package of one of the project's extras; the message says which."""


def require(module: str, extra: str, what: str) -> None:
    """Raise :class:`MissingExtra` naming ``extra`` when ``module`` cannot be imported."""
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a broken or blocked parent package counts as missing
        found = False
    if not found:
        raise MissingExtra(
            f"{what} needs {module}, which is in the project's '{extra}' extra (not in the "
            f"serving install or the image): pip install 'grasp-service[{extra}]', or "
            "scripts/ensure-venv.sh dev"
        )


def require_figures(what: str) -> None:
    require("matplotlib", "report", what)
