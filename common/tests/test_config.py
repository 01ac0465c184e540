import math

import pytest

from rigcommon.config import ConfigError, config_hash, fnv1a64, lcm_url, load_rig


def test_both_rigs_load_with_table_1_limits():
    pc = load_rig("powercube7")
    assert [round(math.degrees(j.max)) for j in pc.joints] == [160, 95, 160, 120, 90, 120, 360]
    assert [round(math.degrees(j.min)) for j in pc.joints] == [-160, -95, -160, -50, -90, -120, -360]
    assert [j.max_velocity for j in pc.joints] == [2.618] * 5 + [4.189, 6.283]
    assert [c.channel for c in pc.cameras] == ["CAMERA_LEFT", "CAMERA_RIGHT"]
    v2 = load_rig("vertical2")
    assert (v2.robot.l1, v2.robot.l2) == (0.21, 0.21)
    assert [c.channel for c in v2.cameras] == ["CAMERA"]


def test_errors_name_the_file_and_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_rig(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("rig: x\nrobot: {kind: powercube7, d1: 0.39}\ncameras: []\n")
    with pytest.raises(ConfigError, match=rf"{bad}.*joints"):
        load_rig(bad)
    bad.write_text("rig: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_rig(bad)


def test_hash_is_fnv1a64_as_in_cpp():
    assert fnv1a64(b"") == 0xCBF29CE484222325
    assert fnv1a64(b"a") == 0xAF63DC4C8601EC8C
    assert len(config_hash("powercube7")) == 16


def test_lcm_url_precedence(monkeypatch):
    assert lcm_url("memq://") == "memq://"
    monkeypatch.setenv("LCM_DEFAULT_URL", "udpm://239.255.76.67:7668?ttl=0")
    assert lcm_url() == "udpm://239.255.76.67:7668?ttl=0"
    monkeypatch.delenv("LCM_DEFAULT_URL")
    assert "recv_buf_size=2097152" in lcm_url()
