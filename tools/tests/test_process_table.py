"""The process table (issue 16) is the one list the launcher, process replay
and the distributed run read: every entry is started by the launcher (in
table order, stopped by rank), offered to `rig replay --process` when it has a
replay, and put on its host by `rig run-distributed`; one more entry is all it
takes to add a process."""
import argparse
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

import rig
from rigcommon.config import RIG_NAMES, REPO_ROOT, load_rig
from rigtools.orchestration import distributed, launcher, process_table
from rigtools.logs import process_replay, replay
from rigtools.orchestration.process_table import EVERY_REMOTE_HOST, Process, Replay, Settings, process_specs

URL = "udpm://239.255.76.67:7697?ttl=0"      # this module's own bus

# Stands in for a process: says RUNNING on PROCESS_STATUS with its pid (the
# arm_bridge stand-in also publishes ARM_STATUS, which the start guard waits
# for) and writes "start NAME" / "stop NAME" lines when started and stopped.
STUB = """
import os, signal, sys, time
import lcm, rig
name, record, url = sys.argv[1:4]
def note(what):
    with open(record, "a") as f:
        f.write(f"{time.monotonic():.6f} {what} {name}\\n")
note("start")
signal.signal(signal.SIGINT, lambda *_: (note("stop"), sys.exit(0)))
lc = lcm.LCM(url)
while True:
    msg = rig.process_status_t()
    msg.utime, msg.name, msg.pid, msg.state = int(time.time() * 1e6), name, os.getpid(), rig.process_status_t.RUNNING
    lc.publish("PROCESS_STATUS", msg.encode())
    if name == "arm_bridge":
        lc.publish("ARM_STATUS", b"")
    time.sleep(0.05)
"""

# What adding a process takes: this one entry (on the vision host, replayable).
EXTRA = Process("extra_proc", lambda s: [str(REPO_ROOT / "build" / "extra_proc"), "--rig", s.rig, *s.url],
                stop_rank=0, failure_stop_rank=2, realtime="vision_proc", host="vision",
                replay=Replay(inputs=lambda rig_cfg: ["VISION_FEATURES"], outputs=("command",),
                              answered=lambda msg, inputs, rig_cfg: []))


def with_extra(monkeypatch, extra: bool):
    if extra:
        monkeypatch.setattr(process_table, "PROCESSES", (*process_table.PROCESSES, EXTRA))
    return process_table.PROCESSES


@pytest.fixture(params=[False, True], ids=["table", "table+extra"])
def table(request, monkeypatch):
    """The table as it is, and with one more entry."""
    return with_extra(monkeypatch, request.param)


def entries_for(table, rig_name):
    kind = load_rig(rig_name).kind
    return [p for p in table if p.runs_for(kind)]


def args_for(rig_name, **kw):
    return SimpleNamespace(rig=rig_name, law=launcher.default_law(rig_name), lcm_url=None, **kw)


def records(path: Path, what: str) -> list[str]:
    lines = path.read_text().split("\n") if path.exists() else []
    return [line.split()[2] for line in lines if line.split()[1:2] == [what]]


# (one more entry, a failure stop): each case starts the whole table, so two cases, not four
@pytest.mark.parametrize("extra, failure", [(False, False), (True, True)], ids=["table", "table+extra-failure"])
def test_the_launcher_starts_every_process_of_the_table_and_stops_it_by_rank(extra, failure, tmp_path, monkeypatch):
    table = with_extra(monkeypatch, extra)
    rig_name = "powercube7"
    procs = process_specs(args_for(rig_name), tmp_path, None)
    record = tmp_path / "record.txt"
    for name, proc in procs.items():
        proc.argv = [sys.executable, "-c", STUB, name, str(record), URL]
    bus = launcher.Rig(procs, URL, start_guard_s=0.0)
    try:
        bus.start(lambda _text: None)
    finally:
        bus.stop(failure)
    wanted = [p for p in entries_for(table, rig_name) if p.host != EVERY_REMOTE_HOST]
    assert records(record, "start") == [p.name for p in wanted]
    rank = (lambda p: p.failure_stop_rank) if failure else (lambda p: p.stop_rank)
    assert records(record, "stop") == [p.name for p in sorted(wanted, key=rank)]
    if failure:        # the simulator, standing in for the hardware, runs on a while after the rest
        times = {line.split()[2]: float(line.split()[0]) for line in record.read_text().splitlines()
                 if line.split()[1] == "stop"}
        before = [p.name for p in sorted(wanted, key=rank)]
        k = before.index("sim_arm")
        assert times["sim_arm"] - times[before[k - 1]] >= process_table.entry("sim_arm").failure_stop_delay_s


@pytest.mark.parametrize("rig_name", RIG_NAMES)
def test_the_launcher_runs_each_process_as_its_entry_says(table, rig_name, tmp_path):
    procs = process_specs(args_for(rig_name), tmp_path, None)
    wanted = [p for p in entries_for(table, rig_name) if p.host != EVERY_REMOTE_HOST]
    assert list(procs) == [p.name for p in wanted]
    fifo = process_table.realtime_available()[0]
    rt = process_table.realtime.settings()
    prio = rt["fifo_priority"]
    for p in wanted:
        argv = p.argv(Settings(rig=rig_name, law=launcher.default_law(rig_name), run_dir=tmp_path))
        prefix = []
        if fifo and p.realtime in prio:     # chrt, or told to raise itself after its start-up
            prefix = (["env", f"{process_table.realtime.ENV}=1"] if p.realtime in rt["after_start_up"]
                      else ["chrt", "-f", str(prio[p.realtime])])
        assert procs[p.name].argv == prefix + argv


def test_process_replay_offers_every_process_whose_entry_has_a_replay(table):
    parser = argparse.ArgumentParser()
    replay.add_arguments(parser)       # built now: with the extra entry when there is one
    for p in table:
        argv = ["--process", p.name, "x.lcmlog"]
        if p.replay is None:
            with pytest.raises(SystemExit):
                parser.parse_args(argv)
            with pytest.raises(ValueError, match="cannot be replayed"):
                process_replay.replay_config(p.name, "powercube7", "ksom", None)
            continue
        assert parser.parse_args(argv).process == p.name
        for rig_name in RIG_NAMES:
            rig_cfg = load_rig(rig_name)
            law = launcher.default_law(rig_name)
            config = process_replay.replay_config(p.name, rig_name, law, None)
            assert config.argv == p.argv(Settings(rig=rig_name, law=law))     # the launcher's program and options
            assert config.inputs == p.replay.inputs(rig_cfg) and config.inputs
            assert len(config.outputs) == len(p.replay.outputs)
    assert {p.name for p in table if p.replay} >= {"vision_proc", "controller"}


def test_distributed_puts_every_process_on_its_host(table, tmp_path):
    hosts = {"robot": "111", "vision": "222"}        # the remote hosts, as `rig run-distributed` passes them
    args = args_for("powercube7", hosts=[f"{h}={pid}" for h, pid in hosts.items()])
    procs = process_specs(args, tmp_path, None)
    wanted = {n for p in entries_for(table, "powercube7")
              for n in ([p.instance(h) for h in hosts] if p.host == EVERY_REMOTE_HOST else [p.name])}
    assert set(procs) == wanted
    for name, proc in procs.items():
        p, host = process_table.entry(name), distributed.host_of(name)
        assert host in distributed.HOSTS
        assert (p.instance(host) == name) if p.host == EVERY_REMOTE_HOST else (host == p.host)
        if host in hosts:
            assert proc.argv[:3] == ["nsenter", f"--net=/proc/{hosts[host]}/ns/net", "--"], (name, proc.argv)
        else:
            assert host == process_table.LAUNCHER_HOST and proc.argv[0] != "nsenter", (name, proc.argv)


def test_a_process_in_the_table_is_not_started_twice_nor_a_name_reused():
    with pytest.raises(ValueError, match="repeat"):
        process_table._valid((*process_table.PROCESSES, process_table.entry("sim_arm")))
    with pytest.raises(ValueError, match="host"):
        process_table._valid((Process("x", lambda s: [], 0, 0, host="elsewhere"),))


def test_the_default_law_is_the_controller_configs(tmp_path, monkeypatch):
    cfg = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", cfg)
    text = (cfg / "controller.yaml").read_text()
    (cfg / "controller.yaml").write_text(text.replace("  law: pd-rbf ", "  law: pd ", 1))
    monkeypatch.setenv("RIG_CONFIG_DIR", str(cfg))
    assert launcher.default_law("vertical2") == "pd" and launcher.default_law("powercube7") == "ksom"


def test_process_replay_branches_on_the_rig_kind_not_its_name(tmp_path):
    """A vertical2-kind rig under another name: its controller answers ARM_STATUS."""
    lab = tmp_path / "lab2.yaml"
    lab.write_text((REPO_ROOT / "config" / "rigs" / "vertical2.yaml").read_text().replace(
        "rig: vertical2", "rig: lab2", 1))
    assert load_rig(lab).name == "lab2" and load_rig(lab).kind == "vertical2"
    cmd = rig.joint_command_t()
    cmd.features_seq = 41
    config = process_replay.replay_config("controller", str(lab), "pd", None)
    assert config.answered(cmd) == [("ARM_STATUS", 41)]
    assert process_replay.replay_config("controller", "powercube7", "ksom", None).answered(cmd) == \
        [("VISION_FEATURES", 41)]


def controller_config():
    from rigcommon.config import process_config
    c = process_config("controller", "powercube7")
    ff = "feed-forward" if c["feed_forward"] else "no feed-forward"
    return c["ksom"]["servo"]["kp"], c["kp"], ff


@pytest.mark.parametrize("flags, says", [
    ([], "law ksom (Kp {ksom:g} s^-1, {ff}), "),                         # as config/controller.yaml says
    (["--no-feed-forward"], "law ksom (Kp {ksom:g} s^-1, no feed-forward), "),
    (["--feed-forward"], "law ksom (Kp {ksom:g} s^-1, feed-forward), "),
    (["--ksom-paper"], "law ksom (Kp {base:g} s^-1, no feed-forward), paper-literal"),
    (["--ksom-paper", "--feed-forward"], "law ksom (Kp {base:g} s^-1, feed-forward), paper-literal"),
])
def test_rig_runs_options_reach_the_controller(flags, says, tmp_path):
    """`rig run`'s feed-forward and paper-literal options, through the table, as the controller reads them
    (its --check prints the law it would run)."""
    import subprocess
    from rigtools.models import ensure_model
    ksom, base, ff = controller_config()
    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    args = parser.parse_args(["--rig", "powercube7", "--law", "ksom", *flags])
    model = ensure_model("powercube7", lambda _text: None)
    argv = process_table.realtime.program_argv(process_specs(args, tmp_path, model)["controller"].argv)
    out = subprocess.run([*argv, "--check"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert says.format(ksom=ksom, base=base, ff=ff) in out.stdout, out.stdout


def test_the_paper_literal_ksom_law_needs_law_ksom(tmp_path):
    import subprocess
    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    args = parser.parse_args(["--rig", "powercube7", "--law", "ibvs-global", "--ksom-paper"])
    argv = process_table.realtime.program_argv(process_specs(args, tmp_path, None)["controller"].argv)
    out = subprocess.run([*argv, "--check"], capture_output=True, text=True)
    assert out.returncode != 0 and "--ksom-paper selects the paper-literal ksom law: it needs law ksom" in out.stderr
