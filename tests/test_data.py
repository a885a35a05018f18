"""The shipped-data locator (mtcommon.data) and the one YAML error type."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.cli import main
from mtcommon import data
from mtcommon.data import data_dir, data_path, resolve
from mtcommon.yamlio import FileError, ParamsError

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    for names in data.ENV.values():
        for name in names:
            monkeypatch.delenv(name, raising=False)


def test_checkout_folders_are_found() -> None:
    assert data_dir("params") == ROOT / "params"
    assert data_dir("missions") == ROOT / "missions"
    with pytest.raises(ValueError, match="known: params, missions"):
        data_dir("models")


def test_a_shipped_mission_by_name_and_by_path() -> None:
    assert resolve("missions", "paper-slalom") == ROOT / "missions" / "paper-slalom.yaml"
    assert resolve("scenarios", "f1star") == ROOT / "params" / "scenarios" / "f1star.yaml"
    mine = ROOT / "tests" / "data" / "anything.yaml"
    assert resolve("missions", mine) == mine  # a path is a path, existing or not
    assert resolve("missions", "plans/x.plan") == Path("plans/x.plan")


def test_an_unknown_mission_name_lists_the_shipped_ones() -> None:
    with pytest.raises(FileNotFoundError, match=r"no mission named 'paper-slalon' in .*missions "
                       r"\(available: figure-8, line-0\.3, .*paper-slalom, square\)"):
        resolve("missions", "paper-slalon")


def test_paths_as_the_shipped_files_write_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert data_path("missions/training/random.yaml") == ROOT / "missions" / "training" / "random.yaml"
    assert data_path("params/eval/tuning.yaml") == ROOT / "params" / "eval" / "tuning.yaml"
    assert data_path("elsewhere/x.yaml") == Path("elsewhere/x.yaml")
    monkeypatch.chdir(tmp_path)  # not the checkout: a shipped path still resolves
    assert resolve("missions", "missions/square.yaml") == ROOT / "missions" / "square.yaml"


def test_the_environment_overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "mine.yaml").write_text("name: mine\n")
    monkeypatch.setenv("META_TRACKING_MISSIONS", str(tmp_path / "m"))
    assert resolve("missions", "mine") == tmp_path / "m" / "mine.yaml"
    monkeypatch.setenv("SITL_PARAMS_DIR", str(tmp_path / "old"))  # the older name still works
    assert data_dir("params") == tmp_path / "old"
    monkeypatch.setenv("META_TRACKING_PARAMS", str(tmp_path / "new"))  # and the documented wins
    assert data_dir("params") == tmp_path / "new"


def test_one_error_type() -> None:
    assert ParamsError is FileError
    assert issubclass(FileError, ValueError)


def test_the_cli_takes_a_mission_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["mission", "check", "paper-slalom"]) == 0
    assert "mission 'paper-slalom' is valid" in capsys.readouterr().out
    assert main(["mission", "check", "no-such-mission"]) == 2
    err = capsys.readouterr().err
    assert "no mission named 'no-such-mission'" in err
    assert "paper-slalom" in err
