"""The gymnasium ids of rem2d-mj's environments, registered when :mod:`rem2d_mj` is imported.

Registration names each environment's class by a string entry point, so it imports gymnasium's
registry only: :mod:`rem2d_mj.env` is imported when an environment is made. gymnasium 1.x
loads no plugin entry points, so ``gymnasium.make("rem2d_mj:Rem2d-v0")`` (gymnasium imports the
module named before the colon) is what works in a fresh interpreter.
"""

from __future__ import annotations

__all__ = ["ENV_ID", "ENV_IDS", "MORPH_ENV_ID", "register_envs"]

ENV_ID = "Rem2d-v0"  # one blueprint; spaces sized by its joints
MORPH_ENV_ID = "Rem2dMorph-v0"  # morphology-conditioned: fixed-size spaces for any blueprint
ENV_IDS = {ENV_ID: "rem2d_mj.env:Rem2dEnv", MORPH_ENV_ID: "rem2d_mj.env:Rem2dMorphEnv"}


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` with gymnasium (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)
