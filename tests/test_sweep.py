"""`companion sweep`: the grid's plan, the rows, Ray against the process pool, resuming."""

from __future__ import annotations

import math
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

from companion.evaluation.holdout import trained_on
from companion.sweep.grid import load_plan
from companion.sweep.run import SweepError, columns, sweep
from companion.sweep.summary import format_summary, losses, paired, summarize
from companion.sweep.table import read_rows, write_rows
from companion.sweep.work import TIMING_COLUMNS
from mtcommon.yamlio import FileError

REPO = Path(__file__).resolve().parents[1]
GRID = """\
name: tiny
seed: 3
variants: [baseline, no_predictor, paper]
fc: [pd]
draws: 3
batch: 1
families:
  thrust:
    missions: [missions/paper-slalom.yaml]
    faults:
      - {kind: thrust_loss, paper_propeller: 4, efficiency: {uniform: [0.55, 0.8]},
         onset_s: {choice: [0.0, 2.0]}}
  bias:
    missions: [missions/line-0.5.yaml]
    correct_z: false
    faults:
      - {kind: attitude_bias, roll_rad: {uniform: [-0.19, -0.12]}}
"""


def grid_file(tmp: Path, text: str = GRID) -> Path:
    p = tmp / "grid.yaml"
    p.write_text(text)
    return p


def comparable(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without the measured compute times, NaN made comparable."""
    return [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
             if k not in TIMING_COLUMNS} for r in rows]


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "companion", "sweep", *args], capture_output=True,
                          text=True, timeout=600, check=False, cwd=REPO)


@pytest.fixture(scope="module")
def pool_rows(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("pool")
    r = sweep(grid_file(tmp), tmp / "out", workers=2, plots=False, progress=None)
    assert (tmp / "out" / "summary.md").exists()
    return r.rows


def test_plan_is_deterministic_and_held_out(tmp_path: Path) -> None:
    a, b = load_plan(grid_file(tmp_path)), load_plan(grid_file(tmp_path))
    assert a.fingerprint == b.fingerprint
    assert [c.id for c in a.chunks] == [c.id for c in b.chunks]
    assert len(a.chunks) == 6
    assert a.runs == 18
    faults = [f for c in a.chunks for case in c.cases for f in case.faults]
    assert len({str(f) for f in faults}) == 6  # six different draws
    assert all(trained_on(f) is None for f in faults)
    other = load_plan(grid_file(tmp_path, GRID.replace("seed: 3", "seed: 4")))
    assert other.fingerprint != a.fingerprint


def test_one_row_per_run(pool_rows: list[dict[str, Any]]) -> None:
    assert len(pool_rows) == 18
    assert [r["variant"] for r in pool_rows[:3]] == ["baseline", "no_predictor", "paper"]
    for r in pool_rows:
        if r["variant"] == "baseline":
            assert r["ratio_to_baseline"] == 1.0
            assert r["relearns"] == 0
        assert 0 < r["avg_dev_cm"] <= r["max_dev_cm"]
        assert r["diverged"] == (r["max_dev_cm"] > 50.0)  # the default corridor
        assert r["faults"].startswith(("thrust_loss:rotor=4,", "attitude_bias:roll_rad=-0.1"))
    # a correction that works: every no_predictor run well below its uncorrected twin
    assert all(r["ratio_to_baseline"] < 0.5 for r in pool_rows if r["variant"] == "no_predictor")
    assert any(r["relearns"] > 0 for r in pool_rows if r["variant"] == "paper")
    drawn = [r["f0.efficiency"] for r in pool_rows if r["family"] == "thrust"]
    assert all(0.55 <= e <= 0.8 for e in drawn)
    assert all(math.isnan(r["f0.efficiency"]) for r in pool_rows if r["family"] == "bias")


def test_paired_comparison_on_the_same_draws(pool_rows: list[dict[str, Any]]) -> None:
    pairs = {(p.family, p.a, p.b): p for p in paired(pool_rows)}
    assert set(pairs) == {(f, a, b) for f in ("thrust", "bias", "all") for a, b in
                          (("no_predictor", "baseline"), ("paper", "baseline"),
                           ("paper", "no_predictor"))}
    assert pairs[("all", "paper", "baseline")].draws == (pairs[("thrust", "paper", "baseline")].draws
                                                          + pairs[("bias", "paper", "baseline")].draws)
    p = pairs[("thrust", "no_predictor", "baseline")]
    assert p.draws == 3
    assert p.a_worse_avg == 0.0
    assert p.a_better_avg == 1.0
    own = sorted(b["avg_dev_cm"] / a["avg_dev_cm"] for a, b in zip(
        [r for r in pool_rows if r["family"] == "thrust" and r["variant"] == "no_predictor"],
        [r for r in pool_rows if r["family"] == "thrust" and r["variant"] == "baseline"],
        strict=True))
    assert p.ratio_p50 == pytest.approx(own[1])


def test_local_ray_gives_the_same_rows_as_the_pool(tmp_path: Path,
                                                   pool_rows: list[dict[str, Any]]) -> None:
    pytest.importorskip("ray")
    res = run_cli("--grid", str(grid_file(tmp_path)), "--out", str(tmp_path / "out"),
                  "--ray", "local", "--workers", "2", "--no-plots")
    assert res.returncode == 0, res.stderr
    assert "on Ray" in res.stdout
    _, types = columns(load_plan(grid_file(tmp_path)))
    rows = read_rows(next((tmp_path / "out").glob("runs.*")), types)
    assert comparable(rows) == comparable(pool_rows)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_interrupted_sweep_resumes(tmp_path: Path, pool_rows: list[dict[str, Any]]) -> None:
    grid, out = grid_file(tmp_path), tmp_path / "out"
    args = [sys.executable, "-m", "companion", "sweep", "--grid", str(grid), "--out", str(out),
            "--workers", "1", "--format", "csv", "--no-plots"]
    # SIGINT restored for the child: a launcher in the background (`nohup ... &`) hands it on
    # ignored, and Python then installs no KeyboardInterrupt for it (the sweep would fly on)
    proc = subprocess.Popen(args, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_default_sigint)  # noqa: PLW1509
    deadline = time.monotonic() + 120
    while not list((out / "chunks").glob("*.csv")) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "run the same command again to resume" in err
    done = len(list((out / "chunks").glob("*.csv")))
    assert 1 <= done < 6
    again = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=600, check=False)
    assert again.returncode == 0, again.stderr
    assert f"resuming, {done} chunks already done" in again.stdout
    assert f"{6 - done} chunks flown" in again.stdout
    _, types = columns(load_plan(grid))
    assert comparable(read_rows(out / "runs.csv", types)) == comparable(pool_rows)


def test_another_grid_in_the_same_directory_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    small = GRID.replace("draws: 3", "draws: 1").replace("[baseline, no_predictor, paper]",
                                                         "[baseline]")
    sweep(grid_file(tmp_path, small), out, workers=1, plots=False, progress=None)
    with pytest.raises(SweepError, match="holds another sweep"):
        sweep(grid_file(tmp_path, small.replace("seed: 3", "seed: 5")), out, workers=1,
              plots=False, progress=None)


@pytest.mark.parametrize(("edit", "message"), [
    (("variants: [baseline, no_predictor, paper]", "variants: [baseline, nope]"),
     r"grid.yaml:3: variants.1: unknown variant 'nope'"),
    (("uniform: [-0.19, -0.12]", "uniform: [-0.12, -0.19]"),
     r"grid.yaml:\d+: families.bias.faults.0.roll_rad: range \[-0.12, -0.19\] is empty"),
    (("paper_propeller: 4, efficiency: {uniform: [0.55, 0.8]}", "paper_propeller: 1, efficiency: 0.6"),
     r"families.thrust: 1000 draws in a row fell on training faults"),
    (("missions/line-0.5.yaml", "missions/nowhere.yaml"),
     r"families.bias.missions.0: no mission file 'missions/nowhere.yaml'"),
    (("{kind: attitude_bias,", "{kind: attitude_bais,"), r"unknown fault kind 'attitude_bais'"),
    (("draws: 3", "draws: 0"), r"draws"),
    (("fc: [pd]", "fc: [pd]\nestimates: [vision, nonesuch]"),
     r"grid.yaml:\d+: estimates.1: no estimate named 'nonesuch'"),
    (("fc: [pd]", "fc: [pd]\nestimates: [vision]\nestimate_delay_s: {uniform: [0.1, 0.9]}"),
     r"estimate_delay_s: delay must lie in \[0, 0.5\] s"),
])
def test_grid_errors_name_the_place(tmp_path: Path, edit: tuple[str, str], message: str) -> None:
    assert edit[0] in GRID
    with pytest.raises(FileError, match=message):
        load_plan(grid_file(tmp_path, GRID.replace(*edit)))


def test_cli_refuses_a_bad_grid_before_flying(tmp_path: Path) -> None:
    res = run_cli("--grid", str(grid_file(tmp_path, GRID.replace("fc: [pd]", "fc: [pdx]"))),
                  "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert "fc.0: FC profile must be pd or px4, got 'pdx'" in res.stderr
    assert not (tmp_path / "out").exists()


def _row(variant: str, avg: float, **kw: Any) -> dict[str, Any]:
    return {"family": "f", "fc": "pd", "variant": variant, "avg_dev_cm": avg, "max_dev_cm": 2 * avg,
            "ratio_to_baseline": kw.get("ratio", math.nan), "diverged": kw.get("diverged", False),
            "relearns": 0}


def test_summary_percentiles_and_rates() -> None:
    rows = [_row("a", float(i), ratio=0.5 if i < 90 else 2.0, diverged=i >= 95) for i in range(100)]
    rows.append(_row("a", math.nan))  # a vehicle that blew up: the worst run, not a missing one
    (s,) = summarize(rows)
    assert s.runs == 101
    assert s.avg_p50 == pytest.approx(50.0)
    assert s.avg_p90 == pytest.approx(90.0)
    assert s.max_p50 == pytest.approx(100.0)
    assert s.avg_p99 > 98.0
    assert s.diverged == pytest.approx(5 / 101)
    assert s.worse_than_baseline == pytest.approx(10 / 100)


def test_losses_say_where_along_a_drawn_parameter_a_variant_lost() -> None:
    """A method that loses only at long delays: the loss table puts every loss in the top third
    of the delays and none in the others, and a parameter of three values gets one part each."""
    rows = []
    for draw in range(30):
        delay = 0.002 * draw  # 0 .. 58 ms
        onset = (0.0, 2.0, 4.0)[draw % 3]
        lost = draw >= 20
        for variant, avg in (("rule", 1.0), ("best", 1.2 if lost else 0.8)):
            rows.append({**_row(variant, avg), "mission": "m", "draw": draw, "start": 0,
                         "estimate": "mocap", "estimate_delay_s": delay, "f0.onset_s": onset})
    found = {x.parameter: x for x in losses(rows, ["estimate_delay_s", "f0.onset_s"])}
    by_delay = found["estimate_delay_s"]
    assert (by_delay.a, by_delay.b, by_delay.draws) == ("best", "rule", 30)
    assert by_delay.a_worse == pytest.approx(10 / 30)
    assert [(n, w) for _, _, n, w in by_delay.parts] == [(10, 0.0), (10, 0.0), (10, 1.0)]
    assert by_delay.parts[2][:2] == pytest.approx((0.040, 0.058))
    assert [p[0] for p in found["f0.onset_s"].parts] == [0.0, 2.0, 4.0]
    assert "| mocap | f | pd | best | rule | 30 | 33.3 % | estimate_delay_s | 0 % of 10" in \
        format_summary(summarize(rows), "t", paired(rows), list(found.values()))
    # where the later variant never loses, nothing is listed
    assert losses([r for r in rows if r["draw"] < 20], ["estimate_delay_s"]) == []


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_tables_read_back_exactly(tmp_path: Path, fmt: str) -> None:
    if fmt == "parquet":
        pytest.importorskip("pyarrow")
    types = {"s": str, "i": int, "x": float, "b": bool}
    rows = [{"s": "a,b;c", "i": 3, "x": 0.1 + 0.2, "b": True},
            {"s": "", "i": -1, "x": math.nan, "b": False}]
    path = tmp_path / f"t.{fmt}"
    write_rows(rows, list(types), types, path)
    back = read_rows(path, types)
    assert comparable(back) == comparable(rows)
    assert back[0]["x"] == 0.1 + 0.2
    assert not list(tmp_path.glob("*.tmp"))


def test_an_unreachable_ray_cluster_is_a_clear_error(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = run_cli("--grid", str(grid_file(tmp_path)), "--out", str(tmp_path / "out"),
                  "--ray", f"127.0.0.1:{port}", "--no-plots")
    assert res.returncode == 2
    assert f"cannot reach the Ray cluster at 127.0.0.1:{port}" in res.stderr


def test_estimate_axis_pairs_variants_on_the_same_errors() -> None:
    """Every draw flown under every profile, with a drawn delay; variants of a draw share its
    start and its estimate errors, so their rows pair (and the no-delay profile differs)."""
    from companion.sweep.work import run_chunk  # noqa: PLC0415 - the worker's entry point

    text = GRID.replace("fc: [pd]", "fc: [pd]\nestimates: [ideal, vision]\n"
                        "estimate_delay_s: {choice: [0.05]}").replace("draws: 3", "draws: 1")
    tmp = Path(tempfile.mkdtemp())
    plan = load_plan(grid_file(tmp, text))
    assert sorted(c.estimate for c in plan.chunks) == ["ideal", "ideal", "vision", "vision"]
    assert "estimate_delay_s" in plan.param_columns
    rows = [r for c in plan.chunks if c.family == "thrust"
            for r in run_chunk(c, plan.name, plan.param_columns)]
    assert {(r["estimate"], r["estimate_delay_s"]) for r in rows} == {("ideal", 0.05),
                                                                       ("vision", 0.05)}
    by = {(r["estimate"], r["variant"]): r for r in rows}
    assert by[("vision", "baseline")]["avg_dev_cm"] != by[("ideal", "baseline")]["avg_dev_cm"]
    pairs = {(p.estimate, p.a, p.b) for p in paired(rows)}
    assert ("vision", "no_predictor", "baseline") in pairs


SMALL = """\
name: small
seed: 5
variants: [baseline]
fc: [pd]
draws: 4
batch: 1
families:
  bias:
    missions: [missions/line-0.5.yaml]
    correct_z: false
    faults:
      - {kind: attitude_bias, roll_rad: {uniform: [-0.19, -0.12]}}
"""


def test_a_damaged_chunk_is_named_and_flown_again_on_resume(tmp_path: Path) -> None:
    grid, out = grid_file(tmp_path, SMALL), tmp_path / "out"
    first = sweep(grid, out, workers=1, fmt="csv", plots=False, progress=None)
    chunks = sorted((out / "chunks").glob("*.csv"))
    assert len(chunks) == 4
    original = [p.read_text() for p in chunks]
    empty, cut, narrow, foreign = chunks
    empty.write_text("")
    cut.write_text(original[1][:len(original[1]) - 40])  # the last row cut off mid-line
    narrow.write_text("\n".join(",".join(line.split(",")[:-1])  # a column dropped
                                for line in original[2].splitlines()) + "\n")
    foreign.write_text(original[0])  # another chunk's rows under this one's name
    said: list[str] = []
    again = sweep(grid, out, workers=1, fmt="csv", plots=False, progress=said.append)
    assert set(again.reflown) == {p.stem for p in chunks}
    assert again.flown == 4
    log = "\n".join(said)
    assert f"{empty}: empty: flying it again" in log
    assert f"{cut}: unreadable (ValueError: line 2: not {len(columns(first.plan)[0])} fields)" in log
    assert f"{narrow}: columns differ" in log
    assert f"{foreign}: rows of another chunk" in log
    assert comparable(again.rows) == comparable(first.rows)
    third = sweep(grid, out, workers=1, fmt="csv", plots=False, progress=None)
    assert third.flown == 0  # the re-flown chunks are trusted now
    assert third.reflown == ()
