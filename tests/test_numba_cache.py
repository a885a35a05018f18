"""The engine's numba cache is dropped when any of its sources changes, kept otherwise."""

from __future__ import annotations

import shutil
from pathlib import Path

from sitl.engine import LAYOUT
from sitl.engine.numba_cache import STAMP, drop_stale, sources_digest

ENGINE = Path(__file__).resolve().parents[1] / "sitl" / "engine"


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "engine"
    pkg.mkdir()
    for name in ("kernel.py", "fc.py"):
        shutil.copy(ENGINE / name, pkg / name)
    return pkg


def test_an_edit_to_an_inlined_file_drops_the_cached_kernels(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    assert drop_stale(pkg)  # no stamp yet: whatever is there was compiled from unknown sources
    cached = pkg / "__pycache__" / "kernel.advance_rows-23.py311.nbi"
    cached.write_bytes(b"index")
    assert not drop_stale(pkg)  # unchanged sources: the cache is kept
    assert cached.exists()
    (pkg / "fc.py").write_text((pkg / "fc.py").read_text() + "\n# an edit\n")
    assert drop_stale(pkg)
    assert not cached.exists()  # kernel.py did not change, its kernel inlines fc.py
    assert (pkg / "__pycache__" / STAMP).read_text() == sources_digest(pkg)


def test_the_installed_engine_is_stamped_with_its_own_sources() -> None:
    stamp = ENGINE / "__pycache__" / STAMP
    assert stamp.read_text() == sources_digest(ENGINE, also=(LAYOUT,))


def test_an_edit_to_the_column_layout_drops_the_cached_kernels(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    layout = tmp_path / "layout.py"
    layout.write_text("N_EP = 25\n")
    assert drop_stale(pkg, also=(layout,))
    cached = pkg / "__pycache__" / "kernel.advance_rows-23.py311.nbi"
    cached.write_bytes(b"index")
    assert not drop_stale(pkg, also=(layout,))
    layout.write_text("N_EP = 35\n")  # a column added: every kernel indexes with the new numbers
    assert drop_stale(pkg, also=(layout,))
    assert not cached.exists()
