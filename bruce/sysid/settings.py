"""``config/sysid.toml``: the settings of the identification procedure, loaded once and checked table by table
(every key required, unknown keys and tables refused; the classes have no code defaults)."""

from __future__ import annotations

from dataclasses import dataclass

from bruce.config import check_keys, load_toml
from bruce.sysid.excitation import ExcitationSettings
from bruce.sysid.fit import FitSettings
from bruce.sysid.run import RunSettings
from bruce.sysid.standing import StandSettings


@dataclass(frozen=True)
class SysidSettings:
    """The four tables of ``config/sysid.toml``."""

    excitation: ExcitationSettings
    run: RunSettings
    fit: FitSettings
    standing: StandSettings


def load_sysid_settings(path: str | None = None) -> SysidSettings:
    """``config/sysid.toml`` (or ``path``): ConfigError (one line) naming the table and key of a typo or a gap."""
    d = check_keys(load_toml(path or "sysid"), ("excitation", "run", "fit", "standing"), "sysid.toml")
    return SysidSettings(ExcitationSettings.from_dict(d.get("excitation")), RunSettings.from_dict(d.get("run")),
                         FitSettings.from_dict(d.get("fit")), StandSettings.from_dict(d.get("standing")))
