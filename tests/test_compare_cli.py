"""`gyroref compare LOG` end to end, in-process: smoother + EKF + peers on a simulated MCAP log."""

from __future__ import annotations

import json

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
