"""Where the shipped parameter files live, in a checkout and in an installed wheel."""

from __future__ import annotations

import os
from pathlib import Path

_ENV = "SITL_PARAMS_DIR"


def params_dir() -> Path:
    """The folder with vehicles/, fc/, scenarios/ and sim.yaml.

    `$SITL_PARAMS_DIR` wins; else the wheel's bundled copy (sitl/_params); else the checkout's
    top-level params/.
    """
    override = os.environ.get(_ENV)
    if override:
        return Path(override)
    here = Path(__file__).resolve().parent
    bundled = here / "_params"
    if bundled.is_dir():
        return bundled
    return here.parent / "params"


def resolve(kind: str, name_or_path: str | Path) -> Path:
    """A shipped file by short name (`hummingbird` in vehicles/) or any path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    candidate = params_dir() / kind / f"{name_or_path}.yaml"
    if not candidate.exists():
        available = sorted(q.stem for q in (params_dir() / kind).glob("*.yaml"))
        raise FileNotFoundError(
            f"no {kind[:-1] if kind.endswith('s') else kind} named {str(name_or_path)!r} in "
            f"{params_dir() / kind} (available: {', '.join(available) or 'none'})"
        )
    return candidate
