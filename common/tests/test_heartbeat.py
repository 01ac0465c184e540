"""PROCESS_STATUS's garbage-collector figures count the collections that can stall a running loop."""
import gc

import rig
from rigcommon.heartbeat import Heartbeat


class Recorder:
    def __init__(self):
        self.messages = []

    def publish(self, channel, data):
        self.messages.append(rig.process_status_t.decode(data))


def gc_figures(msg):
    counters = dict(zip(msg.counter_name, msg.counter_value))
    metrics = dict(zip(msg.metric_name, msg.metric_value))
    return counters["gc_collections"], metrics["gc_pause_max_ms"]


def test_only_collections_while_running_are_counted():
    lc = Recorder()
    hb = Heartbeat(lc, "test")
    try:
        gc.collect()          # start-up's deliberate collection before gc.freeze()
        hb.publish()
        assert gc_figures(lc.messages[-1]) == (0, 0.0)
        hb.state = rig.process_status_t.RUNNING
        gc.collect()
        hb.publish()
        collections, pause_ms = gc_figures(lc.messages[-1])
        assert collections >= 1 and pause_ms > 0
    finally:
        gc.callbacks.remove(hb._gc._on_gc)
