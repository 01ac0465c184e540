"""Rendered cameras agree with the camera model: the LED centroid in the
image is Camera.project of the LED centre within 0.2 px (TinyRenderer, 4×
supersampled spots) and 0.05 px (the flat OpenCV renderer, 16×16 coverage:
measured max 0.02 px over these configurations)."""
import cv2
import numpy as np
import pytest
from pybullet_utils.bullet_client import BulletClient
import pybullet

from sim_arm.camera_render import CameraRenderer, SensorEffects, projection_matrix, to_gray, view_matrix
from sim_arm.flat_render import FlatRenderer
from sim_arm.tests.sampling import in_workspace, random_joints
from sim_arm.urdf import sphere_urdf
from sim_arm.world import World, _load_urdf_text

TOLERANCE_PX = 0.2
TOLERANCE_PX_FOR = {CameraRenderer: TOLERANCE_PX, FlatRenderer: 0.05}
RENDERERS = pytest.mark.parametrize("renderer", [CameraRenderer, FlatRenderer], ids=["tiny", "flat"])


def red_weight(rgb):
    rgb = rgb.astype(float)
    return np.clip(rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]), 0, None)


def green_weight(rgb):
    rgb = rgb.astype(float)
    return np.clip(rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]), 0, None)


def centroid(weight):
    v, u = np.mgrid[0:weight.shape[0], 0:weight.shape[1]]
    total = weight.sum()
    return np.array([(weight * u).sum() / total, (weight * v).sum() / total]), total


class LedAlone:
    """The LED sphere alone in an empty scene: its rendered weight tells
    whether the arm hides part of the LED in the full scene."""

    def __init__(self, camera, radius, rgba, renderer=CameraRenderer):
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.body = _load_urdf_text(self.client, sphere_urdf(radius, rgba), useFixedBase=True)
        self.renderer = renderer(self.client, camera)

    def weight(self, point, radius, weight_fn):
        self.client.resetBasePositionAndOrientation(self.body, [float(x) for x in point], [0, 0, 0, 1])
        return weight_fn(self.renderer.render_rgb([(point, radius)])).sum()


def check_led_projection(rig, world, configs_wanted, rng, weight_fn=red_weight, margin=10,
                         renderer=CameraRenderer):
    radius = rig.robot.led_radius
    rgba = [c / 255 for c in rig.leds["end_effector"]["color"]] + [1]
    renderers = [renderer(world.client, cam) for cam in rig.cameras]
    alone = [LedAlone(cam, radius, rgba, renderer) for cam in rig.cameras]
    errors, occluded, tried = [], 0, 0
    while len(errors) < configs_wanted * len(rig.cameras):
        q = random_joints(rig, rng)
        tip = rig.robot.tip(q)
        if rig.workspace and not in_workspace(rig, tip):
            continue
        if not all(cam.in_image(cam.project(tip), margin) for cam in rig.cameras):
            continue
        tried += 1
        assert tried < 3 * configs_wanted, "too few usable configurations"
        world.set_joint_positions(q)
        images = [r.render_rgb([(tip, radius)]) for r in renderers]
        weights = [weight_fn(img) for img in images]
        if any(w.sum() < 0.97 * a.weight(tip, radius, weight_fn) for w, a in zip(weights, alone)):
            occluded += 1       # the arm hides part of the LED from a camera
            continue
        for w, cam in zip(weights, rig.cameras):
            c, _ = centroid(w)
            errors.append(np.linalg.norm(c - cam.project(tip)))
    for a in alone:
        a.client.disconnect()
    return np.array(errors), occluded


@RENDERERS
def test_led_centroid_is_model_projection_powercube7(powercube7, renderer):
    world = World(powercube7)
    errors, occluded = check_led_projection(powercube7, world, 50, np.random.default_rng(11),
                                            renderer=renderer)
    world.close()
    assert errors.max() < TOLERANCE_PX_FOR[renderer], f"max {errors.max():.3f} px, median {np.median(errors):.3f}"
    assert occluded < 25     # the arm rarely hides its own LED (out of 50 + occluded)
    print(f"powercube7: {len(errors)} LED images, max {errors.max():.3f} px, "
          f"median {np.median(errors):.3f} px, {occluded} occluded configurations skipped")


@RENDERERS
def test_led_centroid_is_model_projection_vertical2(vertical2, renderer):
    world = World(vertical2)
    errors, occluded = check_led_projection(vertical2, world, 50, np.random.default_rng(12),
                                            renderer=renderer)
    world.close()
    assert errors.max() < TOLERANCE_PX_FOR[renderer], f"max {errors.max():.3f} px, median {np.median(errors):.3f}"
    assert occluded == 0     # link visuals lie behind the LED plane


@RENDERERS
def test_target_led_centroid_is_model_projection(powercube7, renderer):
    world = World(powercube7)
    world.set_joint_positions(np.zeros(7))   # arm straight up, out of the workspace views
    radius = float(powercube7.leds["target"]["radius"])
    color = powercube7.leds["target"]["color"]
    renderers = [renderer(world.client, cam) for cam in powercube7.cameras]
    rng = np.random.default_rng(13)
    over_arm = 0
    for _ in range(20):
        p = np.array([rng.uniform(*powercube7.workspace[a]) for a in "xyz"])
        for r, cam in zip(renderers, powercube7.cameras):
            u, v = np.rint(cam.project(p)).astype(int)
            if np.any(r.render_rgb()[max(0, v - 8):v + 9, max(0, u - 8):u + 9] != 20):
                over_arm += 1    # light added over the grey arm saturates green: no exact centroid
                continue
            c, total = centroid(green_weight(r.render_rgb([], [(p, radius, color)])))
            assert total > 0
            assert np.linalg.norm(c - cam.project(p)) < TOLERANCE_PX_FOR[renderer]
    assert over_arm < 10
    world.close()


@RENDERERS
def test_virtual_target_over_the_led_leaves_both_measurable(powercube7, renderer):
    """At convergence the target lies on the end-effector LED: it is added as
    light, so the LED's R − B image is unchanged and the target's G − B image
    is its own disk."""
    world = World(powercube7)
    q = powercube7.robot.home
    tip = powercube7.robot.tip(q)
    world.set_joint_positions(q)
    r_led, r_target = powercube7.robot.led_radius, float(powercube7.leds["target"]["radius"])
    color = powercube7.leds["target"]["color"]
    for cam in powercube7.cameras:
        renderer = renderer(world.client, cam) if isinstance(renderer, type) else type(renderer)(world.client, cam)
        alone = renderer.render_rgb([(tip, r_led)]).astype(float)
        target = tip + np.array([0.004, 0.0, 0.003])
        both = renderer.render_rgb([(tip, r_led)], [(target, r_target, color)]).astype(float)
        assert np.array_equal(both[..., 0] - both[..., 2], alone[..., 0] - alone[..., 2])
        c, _ = centroid(np.clip(both[..., 1] - both[..., 2], 0, None))
        assert np.linalg.norm(c - cam.project(target)) < 0.05
    world.close()


@RENDERERS
def test_hidden_led_is_dark(powercube7, renderer):
    world = World(powercube7)
    renderer = renderer(world.client, powercube7.cameras[0])
    tip = powercube7.robot.tip(powercube7.robot.home)
    assert red_weight(renderer.render_rgb([(tip, 0.012)])).sum() > 0
    world.set_led_hidden(True)
    assert red_weight(renderer.render_rgb([(tip, 0.012)])).sum() == 0
    world.set_led_hidden(False)
    assert red_weight(renderer.render_rgb([(tip, 0.012)])).sum() > 0
    world.close()


@pytest.mark.parametrize("scale", [1, 4])
def test_matrices_map_points_to_tinyrenderer_samples(powercube7, scale):
    """Window coordinates of the GL matrices are the model pixel (at the
    renderer's sample point: column i at x = i, row r at y = H - 1 - r)."""
    cam = powercube7.cameras[0]
    view = np.array(view_matrix(cam)).reshape(4, 4, order="F")
    proj = np.array(projection_matrix(cam, scale=scale)).reshape(4, 4, order="F")
    rng = np.random.default_rng(14)
    for _ in range(20):
        p = np.array([rng.uniform(*powercube7.workspace[a]) for a in "xyz"])
        clip = proj @ view @ np.append(p, 1.0)
        ndc = clip[:3] / clip[3]
        w, h = cam.width * scale, cam.height * scale
        col, row = (ndc[0] + 1) / 2 * w, h - 1 - (ndc[1] + 1) / 2 * h
        u, v = cam.project(p)
        assert col == pytest.approx(scale * (u + 0.5) - 0.5, abs=1e-9)
        assert row == pytest.approx(scale * (v + 0.5) - 0.5, abs=1e-9)
        assert -1 < ndc[2] < 1


def test_sensor_effects(vertical2):
    world = World(vertical2)
    cam = vertical2.cameras[0]
    tip = vertical2.robot.tip(world.joint_state()[0])
    clean = CameraRenderer(world.client, cam).render_rgb([(tip, 0.008)])
    noisy = CameraRenderer(world.client, cam, effects=SensorEffects(noise_sigma=5.0)).render_rgb([(tip, 0.008)])
    blurred = CameraRenderer(world.client, cam, effects=SensorEffects(blur_sigma=1.0)).render_rgb([(tip, 0.008)])
    dark = CameraRenderer(world.client, cam, effects=SensorEffects(exposure=0.5)).render_rgb([(tip, 0.008)])
    diff = noisy.astype(float) - clean
    assert 3.0 < diff[clean[..., 1] < 200].std() < 7.0
    assert red_weight(blurred).max() < red_weight(clean).max()
    assert np.linalg.norm(centroid(red_weight(blurred))[0] - cam.project(tip)) < TOLERANCE_PX
    assert dark.max() <= 128
    assert to_gray(clean).shape == clean.shape[:2]
    world.close()


def test_flat_renderer_draws_tinyrenderers_silhouettes(powercube7, vertical2):
    """The flat renderer draws the scene TinyRenderer draws: the same colours
    and the same arm silhouette to within one pixel (TinyRenderer samples a
    pixel's corner, fillConvexPoly its centre, the cylinders are 24-gons;
    measured: 2-17 % of the silhouette's pixels differ, all on its outline)."""
    rng = np.random.default_rng(15)
    for rig in (powercube7, vertical2):
        world = World(rig)
        for cam in rig.cameras:
            tiny, flat = CameraRenderer(world.client, cam), FlatRenderer(world.client, cam)
            for _ in range(5):
                world.set_joint_positions(random_joints(rig, rng))
                a, b = tiny.render_rgb(), flat.render_rgb()
                arm_a, arm_b = np.any(a != a[0, 0], axis=2), np.any(b != b[0, 0], axis=2)
                assert arm_a.sum() > 100
                grow = lambda m: cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                assert not np.any(arm_a & ~grow(arm_b)) and not np.any(arm_b & ~grow(arm_a))
                for img in (a, b):   # the link and module colours (the LED's blend aside)
                    values, counts = np.unique(img[arm_a & arm_b].reshape(-1, 3), axis=0, return_counts=True)
                    found = {tuple(int(x) for x in c) for c, n in zip(values, counts) if n >= 20}
                    assert found <= {(76, 81, 91), (140, 145, 153), (200, 0, 0)}, found
        world.close()
