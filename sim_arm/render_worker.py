"""Camera rendering in a child process.

TinyRenderer holds the Python GIL for the 4–10 ms of a frame; in the
simulator process that would stall the loop serving the emulated
modules (reply latency p99 ~15 ms measured with rendering in-process). The
worker keeps its own pybullet copy of the scene (kinematics only: it sets
the joints of each Snapshot), renders and publishes the images on LCM. At
most one snapshot is in flight: when the worker is still busy, the frame is
dropped and counted, never queued (a late image is worse than none).
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import traceback


def _worker(rig_path: str, settings, url: str, conn) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent stops us through the pipe
    import lcm

    from rigcommon.realtime import become

    from rigcommon.config import load_rig

    from .cameras import CameraSet
    from .world import World

    try:
        rig = load_rig(rig_path)
        world = World(rig, time_step=settings.time_step, gravity=False)
        cameras = CameraSet(rig, world, settings)
        lc = lcm.LCM(url)
    except Exception:
        conn.send(("failed", traceback.format_exc()))
        return
    become("sim_arm_render")    # the scene is loaded: rendering at its own priority, below every loop
    conn.send(("ready", os.getpid()))
    while True:
        try:
            snap = conn.recv()
        except EOFError:
            break
        if snap is None:
            break
        cameras.apply(snap)
        for i in snap.cameras:
            msg = cameras.render(i, snap.utime, snap.q, snap.led_visible)
            lc.publish(rig.cameras[i].channel, msg.encode())
        conn.send(("done", list(cameras.frames), list(cameras.render_seconds)))
    world.close()


class RenderWorker:
    """Parent side: submit(snapshot) -> bool; poll() collects completions."""

    def __init__(self, rig_path: str, settings, url: str, n_cameras: int, start_timeout: float = 60.0):
        ctx = multiprocessing.get_context("spawn")   # never fork a process holding pybullet
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_worker, args=(str(rig_path), settings, url, child),
                                   name="sim_arm-render", daemon=True)
        self.process.start()
        child.close()
        self.busy = False
        self.dropped = 0
        self.frames = [0] * n_cameras
        self.render_seconds = [0.0] * n_cameras
        if not self.conn.poll(start_timeout):
            self.stop()
            raise RuntimeError("render worker did not start")
        kind, detail = self.conn.recv()
        if kind != "ready":
            self.stop()
            raise RuntimeError(f"render worker failed: {detail}")

    def poll(self) -> None:
        while self.conn.poll():
            kind, frames, seconds = self.conn.recv()
            self.frames, self.render_seconds = frames, seconds
            self.busy = False

    def submit(self, snapshot) -> bool:
        self.poll()
        if not self.process.is_alive():
            raise RuntimeError(f"render worker died (exit code {self.process.exitcode})")
        if self.busy:
            self.dropped += len(snapshot.cameras)
            return False
        self.conn.send(snapshot)
        self.busy = True
        return True

    def stop(self) -> None:
        if self.process.is_alive():
            try:
                self.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=2)
        self.conn.close()
