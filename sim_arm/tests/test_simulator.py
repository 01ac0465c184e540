"""The simulator core without I/O: settings, camera schedule, truth, targets."""
import dataclasses
import math

import numpy as np
import pytest

import rig as rigtypes
from rigcommon.config import ConfigError, load_rig, process_config
from sim_arm.simulator import (SimSettings, Simulator, centred_to_raw,
                               initial_joints, parse_windows)


@pytest.fixture
def sim(request):
    rig = load_rig(request.param)      # a fresh copy: some tests modify it
    s = Simulator(rig, SimSettings.from_config(process_config("sim", rig.name)))
    yield s
    s.close()


def test_settings_from_config_and_errors():
    s = SimSettings.from_config(process_config("sim", "powercube7"))
    assert s.time_step == 1e-3 and s.gravity is False and not s.sensor.active
    with pytest.raises(ConfigError, match="unknown keys"):
        SimSettings.from_config({"time_stpe": 0.001})
    with pytest.raises(ConfigError, match="time_step"):
        SimSettings.from_config({"time_step": 0})


def test_vertical2_starts_at_the_task_start_pixel(vertical2):
    s = SimSettings.from_config(process_config("sim", "vertical2"))
    q = initial_joints(vertical2, s)
    assert q[1] < 0                                   # elbow up
    pixel = vertical2.cameras[0].project(vertical2.robot.tip(q))
    assert pixel == pytest.approx(centred_to_raw(vertical2, s.initial_px), abs=1e-9)
    assert pixel == pytest.approx([159.5 + 80, 119.5 + 15], abs=1e-9)


def test_back_projection(powercube7):
    cam = powercube7.cameras[0]
    p = np.array([0.1, 0.5, 0.2])
    q = cam.point_on_plane(cam.project(p), plane_normal=(0, 1, 0), plane_offset=0.5)
    assert q == pytest.approx(p, abs=1e-9)


def test_parse_windows():
    assert parse_windows(["1:2.5", "4:"]) == [(1.0, 2.5), (4.0, math.inf)]
    for bad in ["3", "2:1", "a:b"]:
        with pytest.raises(ValueError):
            parse_windows([bad])


@pytest.mark.parametrize("sim", ["powercube7"], indirect=True)
def test_cameras_due_at_their_rate(sim):
    counts = [0, 0]
    for _ in range(1000):
        for i in sim.due_cameras():
            counts[i] += 1
        sim.pacer.stepped()
    assert counts == [30, 30]


@pytest.mark.parametrize("sim", ["powercube7"], indirect=True)
def test_target_moves_the_target_led_and_truth(sim):
    msg = rigtypes.target_t()
    msg.kind, msg.n, msg.value, msg.velocity = rigtypes.target_t.TASK_SPACE, 3, [0.1, 0.6, 0.2], [0, 0, 0]
    assert sim.on_target(msg)
    truth = sim.truth(123)
    assert truth.target == pytest.approx([0.1, 0.6, 0.2])
    for k, cam in enumerate(sim.rig.cameras):
        assert truth.target_pixel[2 * k:2 * k + 2] == pytest.approx(cam.project([0.1, 0.6, 0.2]))
        assert truth.ee_pixel[2 * k:2 * k + 2] == pytest.approx(cam.project(sim.tip()))
    img = sim.render(0, 123)
    rgb = np.frombuffer(img.data, np.uint8).reshape(240, 320, 3).astype(int)
    green = np.clip(rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]), 0, None)
    assert green.sum() > 0 and img.seq == 0 and sim.render(0, 124).seq == 1
    msg.kind, msg.n, msg.value = rigtypes.target_t.IMAGE, 2, [1.0, 2.0]
    assert not sim.on_target(msg) and sim.targets_rejected == 1


@pytest.mark.parametrize("sim", ["vertical2"], indirect=True)
def test_image_target_on_vertical2(sim):
    msg = rigtypes.target_t()
    msg.kind, msg.n, msg.value, msg.velocity = rigtypes.target_t.IMAGE, 2, [80.0, 15.0], [0, 0]
    assert sim.on_target(msg)
    truth = sim.truth(1)
    assert truth.target_pixel == pytest.approx([239.5, 134.5])
    assert truth.target[1] == pytest.approx(0.0, abs=1e-12)
    assert sim.rig.cameras[0].project(truth.target) == pytest.approx([239.5, 134.5])


@pytest.mark.parametrize("sim", ["vertical2"], indirect=True)
def test_hide_led_window(sim):
    sim.hide_led_windows = [(0.01, 0.02)]
    assert sim.led_visible()
    sim.step(15)
    assert not sim.led_visible() and not sim.truth(0).ee_visible
    img = sim.render(0, 0)
    rgb = np.frombuffer(img.data, np.uint8).reshape(240, 320, 3).astype(int)
    assert not np.any(rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]) > 50)
    sim.step(10)
    assert sim.led_visible()


@pytest.mark.parametrize("sim", ["vertical2"], indirect=True)
def test_gray8_images(sim):
    sim.rig.cameras[0] = dataclasses.replace(sim.rig.cameras[0], pixel_format="GRAY8")
    sim.cameras.renderers[0].camera = sim.rig.cameras[0]
    img = sim.render(0, 0)
    assert img.pixel_format == rigtypes.image_t.GRAY8 and img.row_stride == 320 and img.size == 320 * 240
