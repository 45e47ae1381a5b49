"""Per-clip presets (config/presets/NAME.yaml): mapping options and balance gains that suit one kind
of clip but cost others (the walk preset: gait clips), selected per clip instead of changing the
global defaults. A preset holds ``lower_body`` (LowerBodyOptions fields), ``dynamic``
(DynamicOptions fields) and ``balance`` (merged over config/controllers/default.yaml) under
``/**: ros__parameters``; ``extends: NAME`` takes another preset's and overrides it."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from .config import load_ros_params, merged, resolve_named
from .errors import ConfigError


@dataclass
class Preset:
    name: str
    lower_body: dict = field(default_factory=dict)
    balance: dict = field(default_factory=dict)
    dynamic: dict = field(default_factory=dict)

    def kinematic_options(self, base=None):
        """``base`` KinematicOptions (None: defaults) with this preset's lower-body options."""
        from .kinematic_mapping import KinematicOptions

        k = base or KinematicOptions()
        return replace(k, lower=replace(k.lower, **self.lower_body)) if self.lower_body else k

    def dynamic_options(self, base=None):
        """``base`` DynamicOptions (None: defaults) with this preset's dynamic-mapping options."""
        from .dynamic_mapping import DynamicOptions

        d = base or DynamicOptions()
        return replace(d, **self.dynamic) if self.dynamic else d


def _section(path, params: dict, name: str, options_type) -> dict:
    section = dict(params.get(name, {}) or {})
    unknown = sorted(set(section) - {f.name for f in fields(options_type)})
    if unknown:
        raise ConfigError(f"{path}: unknown {name} options {', '.join(unknown)}")
    return section


def _preset_params(path, chain: tuple = ()) -> dict:
    """The preset file's parameters, over those of the preset it names in ``extends`` (nested maps
    merged key by key: a preset that differs from another in one option says only that)."""
    if path.resolve() in chain:
        raise ConfigError(f"{path}: presets extend each other in a loop ({' -> '.join(p.stem for p in chain)})")
    params = dict(load_ros_params(path))
    base = params.pop("extends", None)
    if not base:
        return params
    return merged(_preset_params(resolve_named("presets", str(base)), chain + (path.resolve(),)), params)


def load_preset(name_or_path: str) -> Preset:
    from .balance.controller import checked_gains
    from .dynamic_mapping import DynamicOptions
    from .lower_body import LowerBodyOptions

    path = resolve_named("presets", name_or_path)
    params = _preset_params(path)
    balance = checked_gains(dict(params.get("balance", {}) or {}), path)
    return Preset(path.stem, _section(path, params, "lower_body", LowerBodyOptions), balance,
                  _section(path, params, "dynamic", DynamicOptions))
