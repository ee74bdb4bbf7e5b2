"""The Python package against the CLI, an independent path through the same library: the CLI's
CSV files (written by Rust's float formatting) read back here and compared value by value.

The CLI binary is $ISNC, else the workspace's target/release/isnc (what `cargo test --release`
builds). The tests share one reproduce campaign (the paper scenario, 1 seed) in a temporary
folder.
"""

import csv
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import isnc

ROOT = Path(__file__).resolve().parents[2]
ISNC = os.environ.get("ISNC", str(ROOT / "target" / "release" / "isnc"))
RUN = "paper-isnc-L5-lambda0.5-omega0-core"


def cli(*args, check=True):
    p = subprocess.run([ISNC, *args], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"isnc {' '.join(args)} failed:\n{p.stderr}")
    return p


def read_csv(path):
    """Rows of a CSV whose header is preceded by `#` comment lines."""
    with open(path) as f:
        lines = [l for l in f if not l.startswith("#")]
    return list(csv.DictReader(lines))


@pytest.fixture(scope="session")
def campaign(tmp_path_factory):
    """`isnc reproduce --scenarios paper --seeds 1`: its output folder and cache."""
    out = tmp_path_factory.mktemp("reproduce")
    cli("reproduce", "--scenarios", "paper", "--seeds", "1", "--out", str(out))
    return out


@pytest.fixture(scope="session")
def paper_run():
    return isnc.run(isnc.Scenario.preset("paper"), seed=2024)


def test_the_readme_line_equals_the_reproduction_series(campaign, paper_run):
    rows = read_csv(campaign / "series" / f"{RUN}.seeds.csv")
    assert {r["seed"] for r in rows} == {"2024"}
    rate = np.array([float(r["rate_sum"]) for r in rows])
    assert len(rate) == 187
    assert abs(paper_run["rate"].mean() - rate.mean()) <= 1e-12
    # The means file (4 decimals) agrees to its rounding.
    means = read_csv(campaign / "series" / f"{RUN}.csv")
    m = np.array([float(r["rate_sum_mean"]) for r in means])
    assert np.max(np.abs(m - paper_run["rate"])) <= 0.5e-4 + 1e-12
    # Something was served: the comparison is not of zeros.
    assert paper_run["served"].sum() > 0 and paper_run["rate"].max() > 5.0


def test_every_column_equals_the_cli_csv(paper_run, tmp_path):
    path = tmp_path / "run.csv"
    cli("run", "--scenario", "paper", "--seed", "2024", "--csv", str(path))
    rows = read_csv(path)
    assert len(rows) == len(paper_run["n"]) == 187
    col = lambda k, t=float: np.array([t(r[k]) for r in rows])
    assert np.array_equal(col("n", int), paper_run["n"])
    assert np.array_equal(col("served", int), paper_run["served"])
    assert np.array_equal(col("scheduled", int), paper_run["scheduled"])
    assert np.array_equal(col("leakage_violations", int), paper_run["leakage_violations"])
    assert np.array_equal(col("nav_feasible", int).astype(bool), paper_run["nav_feasible"])
    for k, py in [("rate_sum", "rate"), ("nmse_lin", "nmse"), ("est_err_lin", "est_err"),
                  ("pos_err_m", "pos_err")]:
        assert np.array_equal(col(k), paper_run[py]), k
    for prefix, py in [("qb", "q_b"), ("qe", "q_e"), ("qe_hat", "q_e_hat")]:
        xyz = np.stack([col(f"{prefix}_{a}") for a in "xyz"], axis=1)
        assert np.array_equal(xyz, paper_run[py]), py
    # pos_err is the distance between the two tracks.
    d = np.linalg.norm(paper_run["q_e"] - paper_run["q_e_hat"], axis=1)
    assert np.allclose(d, paper_run["pos_err"], rtol=1e-12, atol=1e-12)


def test_the_summary_is_the_runs_table_and_the_json(campaign, paper_run):
    row = next(r for r in read_csv(campaign / "runs.csv") if r["run"] == RUN)
    s = paper_run["summary"]
    assert paper_run["run"] == RUN
    assert abs(s["avg_rate"] - float(row["avg_rate"])) <= 0.5e-6
    assert abs(s["avg_rate"] - paper_run["rate"].mean() / 10) <= 1e-12
    assert abs(s["mean_served"] - paper_run["served"].mean()) <= 1e-12
    doc = __import__("json").loads(
        cli("run", "--scenario", "paper", "--seed", "2024", "--json").stdout
    )
    timing = {"alloc_us_median"}  # a wall time, the one field two runs differ in
    assert doc["run"] == RUN
    assert {k: v for k, v in doc["summary"].items() if k not in timing} == {
        k: v for k, v in s.items() if k not in timing
    }
    assert [x["rate_sum"] for x in doc["slots"]] == paper_run["rate"].tolist()


def test_reproduce_reads_the_cli_cache(campaign):
    r = isnc.reproduce("paper", seeds=1, cache=campaign / "cache", as_frame=False)
    assert r["ran"] == 0 and r["loaded"] > 20
    runs = r["runs"]
    csv_rows = read_csv(campaign / "runs.csv")
    assert len(runs["run"]) == len(csv_rows)
    by_name = {(x["variant"], x["run"]): x for x in csv_rows}
    for i, name in enumerate(runs["run"]):
        x = by_name[(runs["variant"][i], name)]
        assert abs(runs["avg_rate"][i] - float(x["avg_rate"])) <= 0.5e-6
        assert abs(runs["mean_nmse_lin"][i] - float(x["mean_nmse_lin"])) <= 0.5e-6
    claims = r["claims"]
    assert list(claims["id"]) == list(range(1, 10))
    held = int(np.sum(claims["holds"]))
    summary = (campaign / "summary.md").read_text()
    assert f"{held} of 9 claims hold" in summary
    # One seed: every interval is unbounded (the spread is unknown), its mean finite.
    finite = ~np.isnan(claims["mean"])
    assert finite.any() and np.all(np.isinf(claims["lo"][finite]))


def test_fields_read_change_and_reach_the_run(tmp_path):
    sc = isnc.Scenario.preset("paper")
    assert sc["system.p_max_dbm"] == 30.0
    assert sc.seed == 2024 and sc.slots == 187 and sc.users == 10
    before = sc.hash
    sc["system.noise_echo_dbm"] = -75
    assert sc["system.noise_echo_dbm"] == -75 and sc.hash != before
    sc["system.slots"] = 40
    r = isnc.run(sc)
    path = tmp_path / "set.csv"
    cli("run", "--set", "system.noise_echo_dbm=-75", "--set", "system.slots=40",
        "--csv", str(path))
    rows = read_csv(path)
    assert len(rows) == 40 == len(r["rate"])
    assert np.array_equal([float(x["nmse_lin"]) for x in rows], r["nmse"])
    same = isnc.Scenario.preset("paper").with_set(
        ["system.noise_echo_dbm=-75", "system.slots=40"])
    assert same.hash == sc.hash


def cli_error(*args):
    p = cli(*args, check=False)
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("isnc: error: ")
    return line[len("isnc: error: "):]


def test_errors_carry_the_cli_text():
    with pytest.raises(isnc.ScenarioError) as e:
        isnc.Scenario.resolve("papr")
    assert str(e.value) == cli_error("run", "--scenario", "papr")
    assert "not a preset" in str(e.value)

    sc = isnc.Scenario.preset("paper")
    with pytest.raises(isnc.ScenarioError) as e:
        sc["system.rcs"] = -0.1
    assert "system.rcs" in str(e.value) and "positive" in str(e.value)
    assert str(e.value) == cli_error("run", "--set", "system.rcs=-0.1")
    assert sc["system.rcs"] == 0.1, "a rejected change leaves the scenario as it was"

    with pytest.raises(isnc.ScenarioError) as e:
        sc["system.g_mff"] = 1.0
    assert "g_mff" in str(e.value)
    assert str(e.value) == cli_error("run", "--set", "system.g_mff=1.0")

    with pytest.raises(isnc.CoreError) as e:
        isnc.run(sc, lam=1.5)
    assert str(e.value) == cli_error("run", "--chase", "1.5")
    with pytest.raises(isnc.CoreError):
        isnc.run(sc, L=9)
    with pytest.raises(isnc.ArgumentError) as e:
        isnc.run(sc, scheme="foo")
    assert str(e.value) == cli_error("run", "--scheme", "foo")
    assert issubclass(isnc.ScenarioError, isnc.IsncError)
    with pytest.raises(KeyError):
        sc["system.nonexistent"]


def test_a_run_releases_the_gil():
    sc = isnc.Scenario.preset("paper")
    sc["system.slots"] = 4000  # about half a second
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    isnc.run(sc)
    end = time.perf_counter()
    done.set()
    t.join()
    during = [x for x in ticks if start < x < end]
    # Held GIL: the counter would stall for the whole run (a tick or two at most).
    assert end - start > 0.05 and len(during) >= 10, (end - start, len(during))
