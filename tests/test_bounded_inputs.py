"""Inputs from outside bounded (issue 13, item 5): YAML, JSON, model artifacts.

Each hostile file is refused with the file named; the YAML bombs by the real CLIs, with the
peak memory of their process measured (os.wait4), since the bombs' harm was memory."""

from __future__ import annotations

import json
import subprocess
import sys
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest

from companion.bounded import BoundError, check_zip, json_depth, loads
from companion.flight.fly import FlightConfig, FlightError, prepare
from companion.learning.model import MAX_STEPS, ModelError, load_model
from companion.mission import load_mission
from mtcommon.yamlio import MAX_BYTES, FileError, ParamsError, load_located, read_yaml

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "params" / "models" / "paper-table1-px4"

# The billion laughs: nine levels of nine aliases, 9**9 = 387 million strings once expanded
# (the composed graph is 90 nodes).
BOMB = "".join(
    ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n']
    + [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n" for i in range(1, 9)])


# Run through a small wrapper: a child forked from pytest itself counts pytest's own resident
# memory at the fork in its peak (422 MB late in a run), the wrapper's child does not.
_MEASURE = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr); "
            "sys.exit(r.returncode)")


def peak_rss_mb(args: list[str]) -> tuple[int, str, float]:
    """Run a command: its exit code, its stderr and its peak resident memory (MB), as the
    kernel counted it."""
    r = subprocess.run([sys.executable, "-c", _MEASURE, *args], capture_output=True, text=True,
                       timeout=120, check=False, cwd=ROOT)
    *err, peak_kb = r.stderr.rstrip("\n").split("\n")
    return r.returncode, "\n".join(err), int(peak_kb) / 1024


def test_the_alias_bomb_is_refused_by_both_loaders_naming_the_file(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BOMB)
    with pytest.raises(ParamsError, match=rf"^{bomb}:\d+: more than 200000 nodes once aliases"):
        load_located(bomb)
    with pytest.raises(FileError, match=rf"^{bomb}:\d+: more than 200000 nodes once aliases"):
        read_yaml(bomb)


def test_mission_check_and_sitl_run_refuse_the_alias_bomb_in_little_memory(
        tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(BOMB)
    code, err, peak = peak_rss_mb([sys.executable, "-m", "companion", "mission", "check",
                                   str(bomb)])
    assert code == 2, err
    assert f"{bomb}:" in err
    assert "aliases are expanded: refused" in err
    code, err, peak_sitl = peak_rss_mb([sys.executable, "-m", "sitl", "run", "--scenario",
                                        str(bomb), "--instance", "59"])
    assert code == 2, err
    assert f"{bomb}:" in err
    assert "aliases are expanded: refused" in err
    # the whole interpreter with numpy and pydantic is ~100-150 MB; the bomb once took 5.7 GB
    print(f"peak resident memory: mission check {peak:.0f} MB, sitl run {peak_sitl:.0f} MB")
    assert max(peak, peak_sitl) < 400, (peak, peak_sitl)


def test_a_recursive_alias_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "loop.yaml"
    p.write_text("a: &a [1, *a]\n")
    with pytest.raises(FileError, match=rf"^{p}:1: an alias refers to its own anchor"):
        read_yaml(p)


def test_a_100_mb_file_is_refused_by_its_size_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    with big.open("wb") as f:  # sparse: 100 MB that cost no disk
        f.truncate(100 * 1024 * 1024)
    with pytest.raises(FileError, match=rf"^{big}: larger than {MAX_BYTES // 1024} KiB"):
        read_yaml(big)
    with pytest.raises(FileError, match=rf"^{big}: larger than"):
        load_mission(big)


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000,
                                  "".join(f"{' ' * i}k{i}:\n" for i in range(200)) + "  " * 200
                                  + "x: 1\n"])
def test_deep_nesting_is_refused_naming_the_file_and_line(tmp_path: Path, text: str) -> None:
    p = tmp_path / "deep.yaml"
    p.write_text(text)
    with pytest.raises(ParamsError, match=rf"^{p}:\d+: nested deeper than 32 levels"):
        load_located(p)


def test_non_utf8_and_every_other_error_name_the_file(tmp_path: Path) -> None:
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(FileError, match=rf"^{latin}:1: not UTF-8 \(byte 9: 0xe9\)"):
        load_mission(latin)
    date = tmp_path / "date.yaml"
    date.write_text("when: 2024-13-45\n")  # a timestamp datetime refuses: ValueError
    with pytest.raises(ParamsError, match=rf"^{date}: invalid YAML: ValueError"):
        load_located(date)
    tag = tmp_path / "tag.yaml"
    tag.write_text("x: !!python/object/apply:os.system ['true']\n")
    with pytest.raises(FileError, match=rf"^{tag}:1: invalid YAML"):
        read_yaml(tag)


def test_shipped_yaml_files_fit_the_bounds() -> None:
    files = [*ROOT.glob("params/**/*.yaml"), *ROOT.glob("missions/*.yaml")]
    assert len(files) > 20
    for f in files:
        load_located(f)


def test_json_depth_ignores_brackets_in_strings_and_bounds_decoding() -> None:
    assert json_depth(b'{"a": "[[[{{{", "b": [1, [2]], "c": "\\"]]"}') == 3
    assert json_depth(b"7") == 0
    deep = b"[" * 50_000 + b"]" * 50_000  # json.loads itself raises RecursionError here
    with pytest.raises(BoundError, match="nested 50000 levels deep, over the bound of 8"):
        loads(deep, "payload", max_bytes=1 << 20, max_depth=8)
    with pytest.raises(BoundError, match="payload: 20 bytes, over the 10-byte bound"):
        loads(b"[" + b" " * 18 + b"]", "payload", max_bytes=10, max_depth=8)
    with pytest.raises(BoundError, match="not UTF-8"):
        loads(b'"\xff"', "payload", max_bytes=10, max_depth=8)


# ---------------------------------------------------------------------------- model artifacts
def copy_model(tmp: Path) -> Path:
    d = tmp / "model"
    d.mkdir()
    for f in SHIPPED.iterdir():
        (d / f.name).write_bytes(f.read_bytes())
    return d


def write_bomb(path: Path, inflated_bytes: int) -> None:
    """An .npz whose W0 member holds inflated_bytes of zeros (a valid .npy header first),
    deflated as it is written, 1 MiB at a time: the test never holds it in memory. (Level 1:
    half the time of the default level, for a file four times larger, 9 MB for 2 GiB.)"""
    n = inflated_bytes // 8
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1))
    header["shape"] = (n,)
    chunk = bytes(1 << 20)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z, \
            z.open("W0.npy", "w", force_zip64=True) as member:
        np.lib.format.write_array_header_1_0(member, header)
        for _ in range(inflated_bytes // len(chunk)):
            member.write(chunk)


def test_a_zip_bomb_weights_file_is_refused_before_it_is_inflated(tmp_path: Path) -> None:
    d = copy_model(tmp_path)
    write_bomb(d / "weights.npz", 2 * 1024**3)
    assert (d / "weights.npz").stat().st_size < 16 * 1024**2  # 2 GiB inside, 9 MB on disk
    tracemalloc.start()
    try:
        with pytest.raises(ModelError, match=rf"^{d / 'weights.npz'}: members inflate to over "
                           r"\d+ bytes \(W0.npy: 21474837\d\d bytes\): refused before"):
            load_model(d)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 16 * 1024**2  # nothing near the member's size was allocated


def test_a_high_ratio_member_is_refused_under_the_total_cap(tmp_path: Path) -> None:
    p = tmp_path / "w.npz"
    write_bomb(p, 32 * 1024**2)  # 32 MiB of zeros: under a 64 MiB cap, ~1000-fold
    with pytest.raises(BoundError, match=r"member W0.npy inflates \d+-fold"):
        check_zip(p, max_total_bytes=64 * 1024**2, max_ratio=50, max_members=8)


@pytest.mark.parametrize(("steps", "message"), [
    (1_000_000_000, rf"steps must be a whole number in \[0, {MAX_STEPS}\], got 1000000000"),
    (1e9, r"steps must be a whole number .*got 1000000000.0"),
    (True, r"steps must be a whole number .*got True"),
    (-1, r"steps must be a whole number"),
])
def test_absurd_adaptation_steps_are_refused_before_take_off(tmp_path: Path, steps: object,
                                                             message: str) -> None:
    d = copy_model(tmp_path)
    meta = json.loads((d / "model.json").read_text())
    meta["adaptation"]["steps"] = steps
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelError, match=rf"^{d / 'model.json'}: adaptation {message}"):
        load_model(d)
    mission = load_mission(ROOT / "missions" / "paper-slalom.yaml")
    cfg = FlightConfig(url="udpin://0.0.0.0:14599", mission=mission, method="paper", model=d)
    with pytest.raises(FlightError, match=r"refusing to take off: .*adaptation steps"):
        prepare(cfg)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda m: m | {"layers": [6] + [10] * 20 + [3]}, "in at most 16 layers"),
    (lambda m: m | {"layers": [6, 100_000, 3]}, "of at most 4096 units"),
    (lambda m: m | {"adaptation": m["adaptation"] | {"alpha": 1e6}}, r"alpha must be a number in"),
    (lambda m: m | {"adaptation": m["adaptation"] | {"lambda": float("inf")}},
     "lambda must be a number in"),
    (lambda m: m | {"deep": json.loads("[" * 40 + "]" * 40)}, "nested 41 levels deep"),
])
def test_model_metadata_out_of_range_is_refused(tmp_path: Path, edit: object,
                                                message: str) -> None:
    d = copy_model(tmp_path)
    meta = json.loads((d / "model.json").read_text())
    (d / "model.json").write_text(json.dumps(edit(meta)))  # type: ignore[operator]
    with pytest.raises(ModelError, match=message):
        load_model(d)


def test_an_oversized_model_json_is_refused_unread(tmp_path: Path) -> None:
    d = copy_model(tmp_path)
    with (d / "model.json").open("r+b") as f:
        f.truncate(20 * 1024**2)
    with pytest.raises(ModelError, match=rf"^{d / 'model.json'}: \d+ bytes, over the"):
        load_model(d)
