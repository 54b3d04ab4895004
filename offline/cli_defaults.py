"""Defaults shared by the commands of ``python -m offline`` (:mod:`offline.cli` and the command
groups it adds, :mod:`offline.cli_tables` and :mod:`offline.cli_hands`), here so that those
modules import them one way."""

from __future__ import annotations

from pydantic import ValidationError

from service.settings import Settings, get_settings


def default_hand() -> str:
    """The server's default hand (``GRASP_DEFAULT_HAND``): the commands' default ``--hand``."""
    try:
        return get_settings().default_hand
    except ValidationError:  # another GRASP_ setting is malformed: the server would refuse it
        return str(Settings.model_fields["default_hand"].default)
