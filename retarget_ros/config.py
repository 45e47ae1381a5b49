"""YAML config in the ROS parameter-file form (``<node or /**>: ros__parameters: {...}``).

The same files feed nodes (``--params-file``) and the ROS-free library; this module reads them
for the library side.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from .errors import ConfigError

PACKAGE_ROOT = Path(__file__).resolve().parent.parent


def real_data_dir() -> Path | None:
    """The shared real-mocap folder: RETARGET_DATA_DIR, else ../shared/data beside the source tree."""
    import os

    for c in (os.environ.get("RETARGET_DATA_DIR"), PACKAGE_ROOT.parent / "shared" / "data"):
        if c and Path(c).is_dir():
            return Path(c).resolve()
    return None


def config_dir() -> Path:
    """The config/ folder: the source tree's, else the installed share/retarget_ros/config."""
    candidates = [PACKAGE_ROOT / "config"]
    import sys

    candidates.append(Path(sys.prefix) / "share" / "retarget_ros" / "config")
    for c in candidates:
        if c.is_dir():
            return c
    raise ConfigError(f"no config folder found (looked in {', '.join(map(str, candidates))})")


def load_ros_params(path: str | Path, node_name: str | None = None) -> dict:
    """The ``ros__parameters`` of ``/**`` merged with those of ``node_name`` (node wins)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: config file not found")
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    params: dict = {}
    for key in ("/**", node_name):
        if key and key in doc:
            section = doc[key]
            if not isinstance(section, dict) or "ros__parameters" not in section:
                raise ConfigError(f"{path}: section '{key}' has no 'ros__parameters'")
            params = merged(params, section["ros__parameters"])
    if not params:
        raise ConfigError(f"{path}: no 'ros__parameters' under '/**'" + (f" or '{node_name}'" if node_name else ""))
    return params


def merged(base: dict, overrides: dict | None) -> dict:
    """A new dict: ``base`` with ``overrides`` merged in, nested maps merged key by key."""
    out = dict(base)
    for k, v in (overrides or {}).items():
        out[k] = merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def unknown_keys(overrides: dict | None, base: dict, prefix: str = "") -> list[str]:
    """Dotted paths of the keys of ``overrides`` that ``base`` does not have (nested maps checked
    key by key): what a misspelt or stale entry in a gains or preset file would silently add."""
    out = []
    for k, v in (overrides or {}).items():
        path = f"{prefix}{k}"
        if k not in base:
            out.append(path)
        elif isinstance(v, dict) and isinstance(base[k], dict):
            out += unknown_keys(v, base[k], path + ".")
    return out


def resolve_named(kind: str, name_or_path: str) -> Path:
    """'g1' -> config/robots/g1.yaml; a path is returned as is."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        return p
    candidate = config_dir() / kind / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = sorted(x.stem for x in (config_dir() / kind).glob("*.yaml"))
        raise ConfigError(f"unknown {kind[:-1]} '{name_or_path}' (known: {', '.join(known) or 'none'})")
    return candidate
