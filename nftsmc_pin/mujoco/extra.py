"""The optional ``mujoco`` package, imported where it is used, with an error naming the extra."""

from __future__ import annotations

from ..exceptions import MissingExtraError


def import_mujoco():
    """The ``mujoco`` module, or a :class:`MissingExtraError` naming the extra."""
    try:
        import mujoco
    except ImportError as exc:
        raise MissingExtraError(
            "the MuJoCo plant needs the mujoco package: pip install 'nftsmc-pin[mujoco]' "
            f"(import failed: {exc})") from exc
    return mujoco
