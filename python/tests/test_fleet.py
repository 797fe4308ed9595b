"""``mmae.fleet`` in this process and on a Dask cluster of two worker processes: the same DataFrame, row for
row, as the CLI's fleet.csv of the same recordings; the planted unit marked and only it; a corrupt file a
row with its error."""
import json
import os
import pathlib
import subprocess

import pytest

import mmae

pandas = pytest.importorskip("pandas")
distributed = pytest.importorskip("distributed")

MMAE = os.environ.get("MMAE_BIN", str(pathlib.Path(__file__).resolve().parents[2] / "target" / "release" / "mmae"))


# what differs between the same work in two places: how long it took, how many threads ran it (a worker's
# pool against the fleet's share of the cores), the path the worker was sent
DIFFER = {"timings_s", "bank_s", "seconds", "engine", "source"}


def strip(v):
    """`v` without the DIFFER keys, at any depth."""
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in DIFFER}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """Six units of 2e4 readings (Q 1e-9, R 1e-4, seeds 1-6), unit 3 with three times the white noise,
    and a file that is not a gyro record."""
    d = tmp_path_factory.mktemp("batch")
    for i in range(1, 7):
        mmae.simulate(out=d / f"unit{i}.csv", duration=200, profile="static", q=1e-9, r=9e-4 if i == 3 else 1e-4, seed=i, quiet=True)
    (d / "broken.csv").write_text("t_s,gx,gy,gz\n0,0.1,0.2\n")
    return d


def test_fleet_here_and_on_a_local_cluster_give_the_same_rows(batch, tmp_path, monkeypatch):
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            # the workers started in another working folder: a relative path is this process's
            monkeypatch.chdir(batch.parent)
            rel = batch.name
            here = mmae.fleet(rel, out=tmp_path / "here", quiet=True)
            assert len(here) == 6 * 3 + 1
            marked = set(here.loc[here["outlier"] == True, "file"])  # noqa: E712 (None on the failed row)
            assert marked == {f"{rel}/unit3.csv"}
            broken = here[here["file"].str.endswith("broken.csv")]
            assert len(broken) == 1 and "fields" in broken["error"].iloc[0] and broken["outlier"].iloc[0] is None
            assert here.attrs["summary"]["batch"]["outliers"][0]["file"] == f"{rel}/unit3.csv"
            # the CLI's folder of the same recordings: the same fleet.csv, byte for byte
            cli = tmp_path / "cli"
            done = subprocess.run([MMAE, "fleet", rel, "--out", str(cli), "--quiet"], capture_output=True, text=True, cwd=batch.parent)
            assert done.returncode == 0, done.stderr
            assert (cli / "fleet.csv").read_text() == (tmp_path / "here" / "fleet.csv").read_text()

            there = mmae.fleet(rel, client=client, out=tmp_path / "cluster", quiet=True)
            pandas.testing.assert_frame_equal(here, there, check_exact=True)
            assert (tmp_path / "cluster" / "fleet.csv").read_text() == (cli / "fleet.csv").read_text()
            for name in ("summary.json", "report.html", "fleet_n_k.png", "fleet_allan.png"):
                assert (tmp_path / "cluster" / name).is_file(), name
            # each unit's summary.json, written where the fleet was called, holds the local run's numbers
            for unit in (tmp_path / "here" / "units").iterdir():
                mine = unit / "summary.json"
                theirs = tmp_path / "cluster" / "units" / unit.name / "summary.json"
                assert mine.exists() == theirs.exists(), unit.name
                if mine.exists():
                    a, b = json.loads(mine.read_text()), json.loads(theirs.read_text())
                    assert strip(a) == strip(b), unit.name
            # a second call on the same folder sends no task: every recording is done
            again = mmae.fleet(rel, client=client, out=tmp_path / "cluster", quiet=True)
            assert again.attrs["summary"]["identified_by_this_run"] == 0
            pandas.testing.assert_frame_equal(here, again, check_exact=True)


def test_fleet_refuses_what_identify_would(tmp_path):
    with pytest.raises(ValueError, match="grid"):
        mmae.fleet(tmp_path, out=tmp_path / "o", grid="many", quiet=True)
    with pytest.raises(ValueError, match="no recording"):
        mmae.fleet([], quiet=True)


def test_a_folder_in_use_by_another_fleet_is_refused(batch, tmp_path):
    """While the cluster path's plan holds a folder's lock, another fleet on it is refused and writes
    nothing; once released, the same call runs."""
    unit = batch / "unit1.csv"
    out = tmp_path / "busy"
    todo, lock = mmae._mmae.fleet_plan(["fleet", "--out", str(out), "--quiet", "--", str(unit)])
    try:
        assert [p for p, _ in todo] == [str(unit)]
        before = sorted(p.name for p in out.rglob("*"))
        with pytest.raises(ValueError, match="in use by another fleet run"):
            mmae.fleet(unit, out=out, quiet=True)
        assert sorted(p.name for p in out.rglob("*")) == before
    finally:
        lock.release()
    lock.release()
    assert len(mmae.fleet(unit, out=out, quiet=True)) == 3
