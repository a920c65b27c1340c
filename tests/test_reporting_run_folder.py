"""Default output folders: outside the source tree, and a fresh one per run."""

from pathlib import Path

from sonographer.reporting import default_run_folder


def test_default_run_folder_is_new_and_under_the_runs_root(tmp_path, monkeypatch):
    monkeypatch.setenv("SONOGRAPHER_RUNS", str(tmp_path / "runs"))
    first = default_run_folder("scan", now=0.0)
    assert first.parent == tmp_path / "runs" and first.name.startswith("scan-")
    assert not first.exists()
    first.mkdir(parents=True)
    second = default_run_folder("scan", now=0.0)  # same second: a suffix keeps the earlier run's files
    assert second != first and second.name == first.name + "-2"


def test_default_run_root_is_in_the_home_folder(monkeypatch):
    monkeypatch.delenv("SONOGRAPHER_RUNS", raising=False)
    folder = default_run_folder("scan")
    assert folder.parent == Path.home() / "sonographer-runs"
    repository = Path(__file__).resolve().parents[1]
    assert not folder.resolve().is_relative_to(repository)
