"""Keyword arguments of the Gymnasium envs to quadrl's own config dataclasses.

Every key of :class:`quadrl.config.EnvConfig` (nested ``params`` included) is accepted and
validated by the dataclass itself, so the defaults and the checks live in one place.
"""

from __future__ import annotations

from typing import Any

from omegaconf import OmegaConf

from quadrl.config import ConfigError, EnvConfig, SasConfig
from quadrl.controllers.laws import PRESETS


def env_config(base: EnvConfig | None = None, **keys: Any) -> EnvConfig:
    """``base`` (default: :class:`EnvConfig`'s defaults, the paper's airframe as ``env=default``)
    with ``keys`` merged in; ``params`` may be a dict of airframe keys.

    Raises:
        ConfigError: naming the first unknown key or bad value.
    """
    node = OmegaConf.structured(base if base is not None else EnvConfig)
    return _to_object(node, keys, EnvConfig, "env")


def sas_config(sas: str | SasConfig | dict[str, Any] | None) -> SasConfig:
    """The SAS option: ``None``/``"none"`` (off), a Table 3 preset name (``"param_i"``,
    ``"param_ii"``, ``"param_iii"``), a :class:`SasConfig`, or a dict of its keys."""
    if sas is None or sas == "none":
        return SasConfig()
    if isinstance(sas, SasConfig):
        return sas
    if isinstance(sas, str):
        if sas not in PRESETS:
            raise ConfigError(
                f"sas={sas!r} is invalid: expected 'none', one of {sorted(PRESETS)}, "
                "a SasConfig or a dict of its keys"
            )
        gains = PRESETS[sas]
        return SasConfig(name=sas, k_p=list(gains.k_p), k_d=list(gains.k_d))
    if isinstance(sas, dict):
        return _to_object(OmegaConf.structured(SasConfig), sas, SasConfig, "sas")
    raise ConfigError(f"sas={sas!r} is invalid: expected None, a preset name, SasConfig or dict")


def _to_object(node: Any, keys: dict[str, Any], cls: type, prefix: str) -> Any:
    try:
        obj = OmegaConf.to_object(OmegaConf.merge(node, keys))
    except ConfigError:
        raise
    except Exception as err:  # OmegaConf's message names the key on its first line
        raise ConfigError(f"{prefix}: {str(err).splitlines()[0]}") from None
    assert isinstance(obj, cls)
    return obj
