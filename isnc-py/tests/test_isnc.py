"""The Python package against the CLI, an independent path through the same library: the CLI's
CSV files (written by Rust's float formatting) read back here and compared value by value.

The CLI binary is $ISNC, else the workspace's target/release/isnc (what `cargo test --release`
builds). The tests share one reproduce campaign (the paper scenario, 1 seed) in a temporary
folder.
"""

import csv
import json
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


# --- the calibration map -------------------------------------------------------------------

CAL_GRID = dict(echo_dbm=[-85, -80], q_scale=[1], tracker_model=["cv"], seeds=1)


def test_calibrate_equals_the_cli_map(campaign, tmp_path):
    """A 2-cell map (-85 dBm is the paper preset: its runs come from the campaign's cache)."""
    cache = campaign / "cache"
    out = tmp_path / "map"
    cli("calibrate", "--echo-dbm", "-85,-80", "--q-scale", "1", "--tracker-model", "cv",
        "--seeds", "1", "--out", str(out), "--cache", str(cache))
    rows = read_csv(out / "map.csv")
    m = isnc.calibrate("paper", cache=cache, as_frame=False, **CAL_GRID)
    # The CLI ran the -80 dBm cell into the cache: nothing is run again.
    assert m["ran"] == 0 and m["loaded"] == 48 and m["cells"] == 2 and m["seeds"] == 1
    t = m["map"]
    assert len(rows) == len(t["claim"]) == 2 * 9
    for i, r in enumerate(rows):
        for k in ("tracker_model", "cell", "verdict", "deciding_test", "scenario_hash"):
            assert t[k][i] == r[k], (i, k)
        for k in ("claim", "claims_held", "claims_held_1_8", "leakage_violations",
                  "scheduled_user_slots", "seeds"):
            assert int(t[k][i]) == int(r[k]), (i, k)
        for k in ("echo_dbm", "q_scale", "mean", "lo", "hi", "isnc_gs_ratio_mean",
                  "isnc_gs_ratio_lo", "isnc_gs_ratio_hi", "leakage_rate", "leakage_rate_lo",
                  "leakage_rate_hi"):
            py = float(t[k][i])
            if r[k] == "":  # the CSV leaves infinite and unmeasured values empty
                assert not np.isfinite(py), (i, k, py)
            else:
                assert abs(py - float(r[k])) <= 0.5e-6 * max(1.0, abs(py)), (i, k)
    # The paper cell is the preset: its claim count is the reproduction's.
    paper = [i for i in range(18) if t["echo_dbm"][i] == -85]
    summary = (campaign / "summary.md").read_text()
    assert f"{int(t['claims_held'][paper[0]])} of 9 claims hold" in summary
    assert t["scenario_hash"][paper[0]] == isnc.Scenario.preset("paper").hash
    assert m["best"] in set(t["cell"])


def test_calibrate_refuses_as_the_cli(tmp_path):
    cache = tmp_path / "cache"
    with pytest.raises(isnc.ArgumentError) as e:
        isnc.calibrate("paper", tracker_model=["bogus"], seeds=1, cache=cache)
    assert str(e.value) == cli_error("calibrate", "--tracker-model", "bogus", "--seeds", "1",
                                     "--out", str(tmp_path / "out"), "--cache", str(cache))
    assert "tracker-model" in str(e.value)
    echo = [-99.0 + 0.1 * i for i in range(200)]
    with pytest.raises(isnc.ArgumentError) as e:
        isnc.calibrate("paper", echo_dbm=echo, q_scale=[1], tracker_model=["cv"], seeds=10000,
                       cache=cache)
    assert str(e.value) == cli_error(
        "calibrate", "--echo-dbm", ",".join(str(x) for x in echo), "--q-scale", "1",
        "--tracker-model", "cv", "--seeds", "10000", "--out", str(tmp_path / "out"),
        "--cache", str(cache))
    with pytest.raises(isnc.ArgumentError, match="every axis needs at least one value"):
        isnc.calibrate("paper", echo_dbm=[], seeds=1, cache=cache)
    with pytest.raises(isnc.ArgumentError, match="between 1 and"):
        isnc.calibrate("paper", seeds=0, cache=cache)
    with pytest.raises(isnc.ArgumentError, match="q-scale"):
        isnc.calibrate("paper", q_scale=[-1], echo_dbm=[-85], tracker_model=["cv"], seeds=1,
                       cache=cache)
    assert not cache.exists(), "a refused map runs nothing"


# --- one slot ------------------------------------------------------------------------------

SLOT = 5  # of the paper's slot source at seed 1: sigma_h^2 x 1, 6 users served by the core


def cvec(d):
    return np.array(d["re"]) + 1j * np.array(d["im"])


def slot_arrays(d):
    """isnc.solve_slot's arguments from a slot file's dict."""
    return dict(
        channels=np.array([cvec(c) for c in d["channels"]]),
        h_be=cvec(d["h_be"]),
        sigma_h2=d["sigma_h2"],
        a_e=cvec(d["a_e"]),
        prior_covariance=np.array(d["prior_covariance"]),
        per_gain=np.array(d["per_gain"]),
        omega=d["omega"],
    )


@pytest.fixture(scope="session")
def slot(tmp_path_factory):
    path = tmp_path_factory.mktemp("slot") / "slot.json"
    cli("slot", "dump", "--index", str(SLOT), "--out", str(path))
    d = json.loads(path.read_text())
    return path, d, slot_arrays(d)


def solved(path, *flags):
    p = cli("slot", "solve", str(path), *flags, check=False)
    assert p.returncode in (0, 1), p.stderr
    return json.loads(p.stdout)


def test_solve_slot_core_equals_slot_solve(slot):
    path, d, arrays = slot
    sc = isnc.Scenario.preset("paper")
    assert arrays["channels"].shape == (sc.users, isnc.M_TX)
    r = isnc.solve_slot(sc, **arrays)
    c = solved(path, "--allocator", "core")
    assert r["allocator"] == "core" and r["served"] == c["served"] >= 1
    assert r["served_users"].tolist() == c["served_users"]
    assert r["order"].tolist() == c["order"]
    for k in ("objective", "mse", "sensing_gain", "power", "verified"):
        assert r[k] == c[k], k
    assert r["rates"].tolist() == c["rates"]
    assert r["worst_leakage_rates"].tolist() == c["worst_leakage_rates"]
    assert np.array_equal(r["w_e"], cvec(c["w_e"]))
    for b in c["w"]:
        assert np.array_equal(r["w"][b["user"]], cvec(b)), b["user"]
    unserved = [k for k in range(sc.users) if k not in c["served_users"]]
    assert np.all(r["w"][unserved] == 0)
    # The verifier's verdict is real: every served user meets R_min (5 bit/s/Hz).
    assert r["verified"] and np.all(r["rates"] >= 5.0 - 1e-9)
    # omega weighs the tracking MSE in the objective: the same as the CLI on the same file.
    path2 = path.parent / "omega2.json"
    path2.write_text(json.dumps(dict(d, omega=2.0)))
    c2 = solved(path2, "--allocator", "core")
    r2 = isnc.solve_slot(sc, **dict(arrays, omega=2.0))
    assert r2["objective"] == c2["objective"] != c["objective"]
    assert r2["served_users"].tolist() == c2["served_users"]
    # f64 is a different computation of the same problem.
    r64 = isnc.solve_slot(sc, precision="f64", **arrays)
    assert r64["verified"] and abs(r64["mse"] - r["mse"]) <= 1e-3 * r["mse"]


def test_solve_slot_sdp_equals_slot_solve(slot):
    path, d, arrays = slot
    r = isnc.solve_slot("paper", allocator="sdp", **arrays)
    c = solved(path)
    assert r["allocator"] == c["allocator"] == "sdp"
    assert r["served_users"].tolist() == c["served_users"] and r["served"] >= 1
    assert r["source"] == c["source"] and r["verified"] == c["verified"]
    assert [s["decision"] for s in r["schedules"]] == [s["decision"] for s in c["schedules"]]
    assert abs(r["mse"] - c["mse"]) <= 1e-9 * c["mse"]
    assert r["objective"] == pytest.approx(c["objective"], rel=1e-12)
    for b in c["w"]:
        assert np.allclose(r["w"][b["user"]], cvec(b), rtol=1e-9, atol=1e-12)


def test_solve_slot_over_the_set_equals_slot_solve(tmp_path):
    """An ISNC-E slot (its file carries the set): both allocators robust over the set, as the CLI."""
    path = tmp_path / "set.json"
    cli("slot", "dump", "--scheme", "isnc-set", "--index", str(SLOT), "--out", str(path))
    d = json.loads(path.read_text())
    m = np.array([cvec(c) for c in d["set"]["m"]]).T
    assert m.shape == (isnc.M_TX, 3)
    arrays = dict(slot_arrays(d), set_m=m, set_rho=d["set"]["rho"])
    for allocator in ("core", "sdp"):
        r = isnc.solve_slot("paper", allocator=allocator, **arrays)
        c = solved(path, "--allocator", allocator)
        assert r["served_users"].tolist() == c["served_users"], allocator
        assert r["verified"] and c["verified"], allocator
        assert r["worst_leakage_rates"].tolist() == pytest.approx(c["worst_leakage_rates"], rel=1e-9)
    # Without the set the same arrays are the ball's problem: another verdict on leakage.
    ball = dict(arrays)
    del ball["set_m"], ball["set_rho"]
    rb = isnc.solve_slot("paper", **ball)
    rs = isnc.solve_slot("paper", **arrays)
    assert rb["worst_leakage_rates"].tolist() != rs["worst_leakage_rates"].tolist() or \
        rb["served_users"].tolist() != rs["served_users"].tolist()
    with pytest.raises(isnc.ArgumentError, match="set_m, set_rho"):
        isnc.solve_slot("paper", **dict(ball, set_rho=0.1))
    with pytest.raises(isnc.SlotError, match="set.rho"):
        isnc.solve_slot("paper", **dict(arrays, set_rho=-1.0))


def slot_error(tmp_path, d, **changes):
    """The CLI's error for the slot file with `changes`, without its path."""
    bad = dict(d, **changes)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    text = cli_error("slot", "solve", str(path), "--allocator", "core")
    prefix = f"slot {path}: "
    assert text.startswith(prefix), text
    return text[len(prefix):]


def test_solve_slot_refuses_as_the_cli(slot, tmp_path):
    path, d, arrays = slot

    def refused(**changes):
        with pytest.raises(isnc.SlotError) as e:
            isnc.solve_slot("paper", **dict(arrays, **changes))
        text = str(e.value)
        assert text.startswith("slot <arrays>: "), text
        return text[len("slot <arrays>: "):]

    assert refused(channels=arrays["channels"][:9]) == slot_error(
        tmp_path, d, channels=d["channels"][:9])
    assert "9 channels for params.users = 10" in refused(channels=arrays["channels"][:9])
    cov = np.array(d["prior_covariance"])
    cov[0, 0] = -1.0
    assert refused(prior_covariance=cov) == slot_error(
        tmp_path, d, prior_covariance=cov.tolist())
    assert refused(sigma_h2=-1.0) == slot_error(tmp_path, d, sigma_h2=-1.0)
    assert "sigma_h2" in refused(sigma_h2=-1.0)
    h = arrays["h_be"].copy()
    h[3] = np.nan
    assert refused(h_be=h) == "h_be[3].re: NaN is not a finite number"
    assert "a_e" in refused(a_e=arrays["a_e"][:15])
    with pytest.raises(isnc.ArgumentError) as e:
        isnc.solve_slot("paper", allocator="foo", **arrays)
    with pytest.raises(isnc.ArgumentError, match="precision"):
        isnc.solve_slot("paper", precision="f16", **arrays)
    with pytest.raises(ValueError, match="channels"):
        isnc.solve_slot("paper", **dict(arrays, channels=arrays["channels"][0]))


# --- the error bound and the tracker -------------------------------------------------------

def test_error_bound_is_the_pipelines(slot):
    """The dumped slot's sigma_h^2 (x 1) is what the pipeline's bound gave for its prediction."""
    _, d, _ = slot
    g = d["geometry"]
    q_e = np.array(g["alpha_e_pred"][:3])
    cov = np.array(d["prior_covariance"])[:3, :3]
    sc = isnc.Scenario.preset("paper")
    s = isnc.error_bound(sc, q_e, cov, g["q_b"])
    assert s > 0 and abs(s - d["sigma_h2"]) <= 1e-12 * d["sigma_h2"]
    # The margin is the scenario's (paper: the default, 1): doubling it doubles the bound.
    assert sc.get("bound.margin", 1.0) == 1.0
    sc2 = isnc.Scenario.preset("paper")
    sc2["bound.margin"] = 2.0
    assert isnc.error_bound(sc2, q_e, cov, g["q_b"]) == pytest.approx(2 * s, rel=1e-12)
    # The paper's input (the diagonal, no margin) is another number; a larger covariance a
    # larger bound.
    assert isnc.error_bound(sc, q_e, cov, g["q_b"], input="paper") != s
    assert isnc.error_bound(sc, q_e, 4 * cov, g["q_b"]) > s
    with pytest.raises(isnc.CoreError) as e:
        isnc.error_bound(sc, q_e, -cov, g["q_b"])
    assert str(e.value).startswith("core: ")
    with pytest.raises(isnc.CoreError):
        isnc.error_bound(sc, q_e, cov, q_e)  # the two UAVs at one point
    with pytest.raises(isnc.ArgumentError, match="covariance or paper"):
        isnc.error_bound(sc, q_e, cov, g["q_b"], input="diag")
    with pytest.raises(ValueError, match="covariance"):
        isnc.error_bound(sc, q_e, cov[:2, :2], g["q_b"])


def transition(dt):
    f = np.eye(6)
    f[:3, 3:] = dt * np.eye(3)
    return f


def test_track_step_predicts_and_updates(slot):
    _, d, arrays = slot
    sc = isnc.Scenario.preset("paper")
    g = d["geometry"]
    f = transition(sc["system.slot_s"])
    q = np.diag(sc["tracker.process_noise"])
    # The previous posterior whose prediction is the dumped slot's.
    x0 = np.linalg.solve(f, g["alpha_e_pred"])
    p0 = np.linalg.solve(f, np.linalg.solve(f, arrays["prior_covariance"] - q).T).T
    p0 = (p0 + p0.T) / 2
    w_e = isnc.solve_slot(sc, **arrays)["w_e"]
    miss = isnc.track_step(sc, x0, p0, g["q_b"], g["v_b"], w_e)
    assert miss["kind"] == "missed"
    assert np.allclose(miss["x_pred"], f @ x0, rtol=1e-12, atol=1e-9)
    p_pred = f @ p0 @ f.T + q
    assert np.allclose(miss["P_pred"], (p_pred + p_pred.T) / 2, rtol=1e-9, atol=1e-12)
    assert np.array_equal(miss["x"], miss["x_pred"]) and np.array_equal(miss["P"], miss["P_pred"])
    # The information is the pipeline's: the dumped slot's per_gain.
    assert np.allclose(miss["per_gain"], arrays["per_gain"], rtol=1e-6,
                       atol=1e-9 * np.abs(arrays["per_gain"]).max())
    # An echo of an E-UAV 3 m east of the prediction: the update moves toward it and shrinks
    # the position covariance.
    truth = np.array(g["alpha_e_pred"]) + np.array([3.0, 0, 0, 0, 0, 0])
    z = isnc.measure(sc, truth, g["q_b"], g["v_b"])
    dq = truth[:3] - np.array(g["q_b"])
    assert z[0] == pytest.approx(np.linalg.norm(dq), rel=1e-12)
    assert z[3] == pytest.approx(dq[2] / np.linalg.norm(dq), rel=1e-12)
    up = isnc.track_step(sc, x0, p0, g["q_b"], g["v_b"], w_e, z=z)
    assert up["kind"] == "accepted" and up["snr"] > 0 and up["nis"] > 0
    before = np.linalg.norm(up["x_pred"][:3] - truth[:3])
    after = np.linalg.norm(up["x"][:3] - truth[:3])
    assert after < 0.5 * before, (before, after)
    assert np.trace(up["P"][:3, :3]) < np.trace(up["P_pred"][:3, :3])
    assert np.allclose(up["P"], up["P"].T)
    # Without AN toward the E-UAV the echo has no signal.
    none = isnc.track_step(sc, x0, p0, g["q_b"], g["v_b"], np.zeros(16), z=z)
    assert none["kind"] == "no-signal" and np.array_equal(none["x"], none["x_pred"])


def test_track_step_refuses_what_the_core_refuses(slot):
    _, d, arrays = slot
    g = d["geometry"]
    x = np.array(g["alpha_e_pred"])
    with pytest.raises(isnc.CoreError) as e:
        isnc.track_step("paper", x, -np.eye(6), g["q_b"], g["v_b"], arrays["a_e"])
    assert str(e.value) == "core: initial covariance is not positive definite", str(e.value)
    with pytest.raises(isnc.CoreError):
        isnc.track_step("paper", x, np.eye(6), g["q_b"], g["v_b"], arrays["a_e"],
                        z=[np.nan, 0, 0, 0])
    with pytest.raises(isnc.ArgumentError, match="w_e"):
        isnc.track_step("paper", x, np.eye(6), g["q_b"], g["v_b"], arrays["a_e"][:4])
    with pytest.raises(ValueError, match="covariance"):
        isnc.track_step("paper", x, np.eye(3), g["q_b"], g["v_b"], arrays["a_e"])
