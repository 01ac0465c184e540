"""Stereo calibration in simulation: a checkerboard rendered by pybullet at
30 poses through the configured cameras, calibrated by vision_calibrate and
compared with the configured truth."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rigcommon.config import load_rig
from rigcommon.config import parse_camera

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("VISION_CALIBRATE_BIN", ROOT / "build" / "vision_proc" / "vision_calibrate"))


@pytest.mark.parametrize("seed", [1, 2])
def test_stereo_calibration_recovers_the_configured_cameras(tmp_path, seed):
    if not BINARY.exists():
        pytest.fail(f"{BINARY} is not built: run `make build` (or set VISION_CALIBRATE_BIN)")
    subprocess.run([sys.executable, "-m", "sim_arm.render_calibration", "--rig", "powercube7", "--out", str(tmp_path),
                    "--seed", str(seed)], check=True, capture_output=True, timeout=120)
    out, report = tmp_path / "calibrated.yaml", tmp_path / "report.json"
    run = subprocess.run([str(BINARY), "--rig", "powercube7", "--images", str(tmp_path), "--output", str(out),
                          "--report", str(report)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    print(run.stderr)
    r = json.loads(report.read_text())
    assert r["sets"] >= 15
    # The renderer is pixel-exact with Camera.project (board corners, mean).
    assert r["corner_vs_model_mean_px"] < 0.1
    assert r["stereo_rms_px"] < 0.2
    truth = {c.name: c for c in load_rig("powercube7").cameras}
    for cam in r["cameras"]:
        assert cam["rms_px"] < 0.2
        assert abs(cam["fx_error_pct"]) < 0.5 and abs(cam["fy_error_pct"]) < 0.5, cam
        assert abs(cam["cx_error_px"]) < 3 and abs(cam["cy_error_px"]) < 3, cam
        assert cam["position_error_m"] < 0.03 and cam["rotation_error_deg"] < 0.5, cam

    # The output is a camera section the rig loaders accept, and it projects
    # like the truth inside the workspace.
    cams = yaml.safe_load(out.read_text())["cameras"]
    for cfg in cams:
        calibrated = parse_camera(cfg, "calibrated.yaml")
        true = truth[cfg["name"]]
        for p in ([0, 0.55, 0.115], [0.3, 0.4, -0.1], [-0.3, 0.75, 0.35]):
            assert abs(calibrated.project(p) - true.project(p)).max() < 1.5
