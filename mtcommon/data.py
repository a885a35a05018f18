"""Where the shipped data lives, in a checkout and in an installed wheel: one locator for both
programs.

Two kinds: `params` (vehicles/, fc/, scenarios/, estimates/, eval/, datasets/, models/, sim.yaml,
companion.yaml, ...) and `missions` (the shipped missions and missions/training/). Each is found,
in this order:

1. an environment variable: META_TRACKING_PARAMS (SITL_PARAMS_DIR, its older name, is still
   read) and META_TRACKING_MISSIONS;
2. the copy an installed wheel carries inside this package (mtcommon/_data/params and
   mtcommon/_data/missions, put there by the wheel build from the top-level folders);
3. the checkout's top-level params/ and missions/ (a source checkout or an editable install),
   which are the source of truth.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

ENV: dict[str, tuple[str, ...]] = {
    "params": ("META_TRACKING_PARAMS", "SITL_PARAMS_DIR"),
    "missions": ("META_TRACKING_MISSIONS",),
}
KINDS = tuple(ENV)
_PATH_SUFFIXES = (".yaml", ".yml", ".plan")


def _package_dir() -> Path:
    return Path(str(resources.files(__package__ or "mtcommon")))


def data_dir(kind: str) -> Path:
    """The folder of shipped `kind` (params or missions), by the order above; FileNotFoundError
    when there is none (an installed package without its data and no override)."""
    if kind not in ENV:
        raise ValueError(f"no shipped data kind {kind!r} (known: {', '.join(KINDS)})")
    for var in ENV[kind]:
        override = os.environ.get(var)
        if override:
            return Path(override)
    bundled = resources.files(__package__ or "mtcommon") / "_data" / kind
    if isinstance(bundled, Path) and bundled.is_dir():
        return bundled
    checkout = _package_dir().parent / kind
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"no shipped {kind}: neither the wheel's copy ({bundled}) nor a checkout's {checkout}; "
        f"set {ENV[kind][0]} to the folder")


def params_dir() -> Path:
    """data_dir("params"): the folder with vehicles/, fc/, scenarios/, sim.yaml, ..."""
    return data_dir("params")


def missions_dir() -> Path:
    """data_dir("missions"): the shipped missions."""
    return data_dir("missions")


def _kind_dir(kind: str) -> Path:
    """`missions`, `params`, or a folder inside params (`vehicles`, `scenarios`, `models`...)."""
    return data_dir(kind) if kind in ENV else data_dir("params") / kind


def data_path(path: str | Path) -> Path:
    """A path as the shipped files and the docs write them, relative to the checkout's top
    (`params/eval/tuning.yaml`, `missions/paper-slalom.yaml`), where the locator finds it; an
    absolute path, or a relative one starting elsewhere, is returned as it is."""
    p = Path(path)
    if not p.is_absolute() and len(p.parts) > 1 and p.parts[0] in ENV:
        return data_dir(p.parts[0]).joinpath(*p.parts[1:])
    return p


def available(kind: str) -> list[str]:
    """The short names of the shipped `kind` files (NAME for NAME.yaml), sorted."""
    folder = _kind_dir(kind)
    return sorted(q.stem for q in folder.glob("*.yaml")) if folder.is_dir() else []


def resolve(kind: str, name_or_path: str | Path) -> Path:
    """A shipped file by short name (`hummingbird` in params/vehicles/, `paper-slalom` in
    missions/) or a path to a file (anything with a .yaml, .yml or .plan suffix, or that exists;
    `params/...` and `missions/...` as data_path finds them). A name that is neither is a
    FileNotFoundError that lists the available names."""
    p = Path(name_or_path)
    if p.exists():
        return p
    if p.suffix in _PATH_SUFFIXES:
        return data_path(p)
    candidate = _kind_dir(kind) / f"{name_or_path}.yaml"
    if not candidate.exists():
        what = kind[:-1] if kind.endswith("s") else kind
        raise FileNotFoundError(
            f"no {what} named {str(name_or_path)!r} in {_kind_dir(kind)} "
            f"(available: {', '.join(available(kind)) or 'none'})"
        )
    return candidate
