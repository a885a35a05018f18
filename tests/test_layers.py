"""The architecture's boundaries, checked (issue 15): what flies imports only what flies.

Three layers and a shared base:
- the online core: what runs on the companion computer in flight (trajectory, mission, tracker,
  the numpy learning core, the MAVSDK link, the ground link, the flight itself);
- the offline stage (datasets, training, evaluation, tuning, sweeps, reports) and the SITL
  orchestration (demo, fleet, the SITL subprocess helper), which may import the core and sitl;
- sitl, the emulator, which never imports the companion;
- mtcommon (YAML with line numbers, the data locator, the command lines' help), which imports
  neither.
Checked two ways: every import statement of a core module, including those inside functions
(read from the source), and the modules a fresh interpreter holds after importing the flight's
entry point.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# the online core: packages whole, or single modules
CORE = (
    "companion", "companion.bounded", "companion.closest_kernel", "companion.config",
    "companion.metrics", "companion.mission", "companion.missioncheck", "companion.modes",
    "companion.plan", "companion.trajectory", "companion.tracker", "companion.ground",
    "companion.flight", "companion.flight.clock", "companion.flight.flightlog",
    "companion.flight.fly", "companion.flight.link", "companion.flight.mission_tasks",
    "companion.flight.relearner", "companion.flight.supervisor",
    "companion.learning", "companion.learning.features", "companion.learning.model",
    "companion.learning.network", "companion.learning.pruning", "companion.learning.rollout",
)
CORE_PACKAGES = ("companion.tracker", "companion.ground")  # every module below them is core
# libraries that never enter the flight path: the training extra, sweeps, log parsing
OFFLINE_LIBRARIES = ("torch", "ray", "pyarrow", "pyulog", "tqdm")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Every absolute import in the file, at any depth (lazy imports inside functions too)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (the project imports absolutely)"
            if node.module:
                found.add(node.module)
    return found


def is_core(name: str) -> bool:
    return name in CORE or any(name.startswith(p + ".") for p in CORE_PACKAGES)


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def core_violations() -> list[str]:
    bad = []
    for path in modules("companion"):
        name = module_name(path)
        if not is_core(name):
            continue
        for imported in sorted(imports_of(path)):
            top = imported.split(".")[0]
            if (top == "companion" and not is_core(imported)) or top == "sitl" \
                    or top in OFFLINE_LIBRARIES:
                bad.append(f"{name} imports {imported}")
    return bad


def test_the_online_core_imports_only_the_core_and_mtcommon() -> None:
    assert core_violations() == []


def test_the_core_list_names_real_modules() -> None:
    """A renamed module must not leave the contract checking nothing."""
    real = {module_name(p) for p in modules("companion")}
    assert [n for n in CORE if n not in real] == []


@pytest.mark.parametrize(("package", "never"), [
    ("sitl", ("companion",)),
    ("mtcommon", ("companion", "sitl", *OFFLINE_LIBRARIES)),
])
def test_the_lower_layers_never_import_the_upper_ones(package: str, never: tuple[str, ...]) -> None:
    bad = [f"{module_name(p)} imports {i}" for p in modules(package)
           for i in sorted(imports_of(p)) if i.split(".")[0] in never]
    assert bad == []


def test_the_flight_entry_point_loads_no_emulator_offline_stage_or_training_library() -> None:
    """What `companion fly` has imported before it flies, in a fresh interpreter."""
    out = subprocess.run(["bash", str(ROOT / "scripts" / "flight-modules")], capture_output=True,
                         text=True, check=True, cwd=ROOT,
                         env={**os.environ, "PYTHON": sys.executable}).stdout.split()
    assert "companion.flight.fly" in out  # it ran
    assert "companion.tracker.tracker" in out
    loaded_offline = [m for m in out if m.split(".")[0] == "sitl"
                      or (m.startswith("companion") and not is_core(m))
                      or m.split(".")[0] in OFFLINE_LIBRARIES]
    # the CLI module is the entry point itself: it imports the rest lazily per subcommand
    assert [m for m in loaded_offline if m != "companion.cli"] == []
