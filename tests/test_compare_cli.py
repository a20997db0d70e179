"""`gyroref compare LOG` end to end, in-process: smoother + EKF + peers on a simulated MCAP log."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from compare.cli import main
from compare.metrics import DEG


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    from imu.io import write_mcap
    from imu.sim import simulate_scenario

    p = tmp_path_factory.mktemp("cmp") / "handheld-indoor.mcap"
    write_mcap(simulate_scenario("handheld-indoor", seed=11, duration_s=60.0), p)
    return p


def test_compare_command_writes_table_plot_and_metrics(sim_log, tmp_path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["compare", str(sim_log), "--peers", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for name in ("ekf", "vqf", "offline_vqf", "fusion", "reference"):
        assert name in text
    assert "device" in text and "not_applicable" in text  # nothing logged by a simulated phone
    assert {p.name for p in out.iterdir()} == {"metrics.json", "metrics.csv", "tracks.parquet", "bias.png"}
    m = pd.read_csv(out / "metrics.csv")
    assert set(m["target"].dropna()) >= {"reference", "truth"}
    ref = m[(m["estimator"] == "reference") & (m["target"] == "truth")]
    # the reference meets the README's claim on simulated walks, 0.02 deg/s per-axis RMS against the truth
    # (measured 0.0034 / 0.0051 / 0.0054 deg/s on this 60 s log; the biases are several deg/s, so a time, sign or
    # unit slip would be far above it)
    assert len(ref) == 3 and (ref["rms_err_all_rad_s"] < 0.02 * DEG).all(), ref["rms_err_all_rad_s"] / DEG
    js = json.loads((out / "metrics.json").read_text())
    assert js["reference"]["status"] in ("ok", "not_converged")
    assert abs(js["threshold_deg_s"] - 0.1) < 1e-12

    # every score has a resolution and a verdict; against exact (simulated) truth the resolution is 0 and the
    # verdict is the 2nd-half RMS against the threshold itself
    assert set(m["verdict"].dropna()) <= {"pass", "fail", "undecided"}
    tr = m[m["target"] == "truth"]
    assert (tr["resolution_rad_s"] == 0.0).all() and np.allclose(tr["judged_at_rad_s"], 0.1 * DEG)
    assert list(tr["verdict"] == "pass") == list(tr["rms_err_late_rad_s"] <= 0.1 * DEG)
    er = m[(m["estimator"] == "ekf") & (m["target"] == "reference")]
    np.testing.assert_allclose(er["resolution_rad_s"], 2.0 * er["target_sigma_median_rad_s"], rtol=1e-9)
    rows = {(r["estimator"], r["target"]): r for r in js["summary"]}
    assert rows[("reference", "truth")]["verdict"] == "pass"  # the reference fared well against the truth
    assert rows[("ekf", "reference")]["resolution_x_deg_s"] < 0.1  # a simulated log: a precise reference
    lines = {tuple(ln.split()[:2]): ln for ln in text.splitlines() if ln.startswith(("ekf", "reference"))}
    assert lines[("reference", "truth")].rstrip().endswith("pass")
    assert rows[("ekf", "truth")]["verdict"] in lines[("ekf", "truth")] and "resolution x/y/z" in text

    # never overwrite without --force: one line, exit 1, before any work
    assert main(["compare", str(sim_log), "-o", str(out), "--reference", "none"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("gyroref: error:") and "--force" in err and err.count("\n") == 1
    assert main(["compare", str(sim_log), "-o", str(out), "--reference", "none", "--force"]) == 0
    m2 = pd.read_csv(out / "metrics.csv")
    assert "reference" not in set(m2["target"].dropna())


def test_compare_command_errors_are_one_line(sim_log, tmp_path, capsys) -> None:
    assert main(["compare", str(sim_log), "-o", str(tmp_path / "o"), "--estimator", "nope"]) == 1
    assert "unknown estimator 'nope'" in capsys.readouterr().err
    assert main(["compare", str(tmp_path / "missing.mcap"), "-o", str(tmp_path / "o2")]) == 1
    assert "missing.mcap" in capsys.readouterr().err


def test_compare_on_a_real_walk_judges_against_the_mocap_truth_at_its_resolution(tyrex_dir, tmp_path,
                                                                                   capsys) -> None:
    import imu

    walk = tyrex_dir / "android" / "Thibaud_Nexus5_NoDist_Texting"
    out = tmp_path / "real"
    assert main(["compare", str(walk), "-o", str(out), "--reference", "none"]) == 0
    text = capsys.readouterr().out
    m = pd.read_csv(out / "metrics.csv")
    half = np.asarray(imu.read(str(walk)).meta.extra["mocap_bias_half_spread_rad_s"])
    assert half.max() > 0.05 * DEG  # the mocap truth is coarser than the 0.1 deg/s threshold allows
    half = np.full(3, half.max())  # one draw per axis: the largest is the truth's 1-sigma on every axis
    for est in ("ekf", "device"):
        t = m[(m["estimator"] == est) & (m["target"] == "truth")].set_index("axis")
        np.testing.assert_allclose(t["resolution_rad_s"], 2.0 * half, rtol=1e-9)
        np.testing.assert_allclose(t["judged_at_rad_s"], np.maximum(0.1 * DEG, 2.0 * half), rtol=1e-9)
        assert set(t["verdict"]) <= {"pass", "fail", "undecided"}
    # the phone's own constant estimate is within 0.11 deg/s of the mocap bias on every axis: a pass at 2σ
    dev = m[(m["estimator"] == "device") & (m["target"] == "truth")].set_index("axis")
    assert set(dev["verdict"]) == {"pass"} and (dev["rms_err_late_rad_s"] < 0.12 * DEG).all()
    at = "/".join(f"{v:.2f}" for v in np.maximum(0.1, 2.0 * np.degrees(half)))
    assert "judged coarser vs truth: truth σ" in text and f"judged at {at} deg/s, not 0.10" in text
    assert "mocap_bias_half_spread_rad_s" in text
