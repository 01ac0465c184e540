"""LCM loss on every link of the distributed rig (each host drops 10 % of the
packets it receives from the bridge, nftables): positioning still ends within
0.1 px, and the logger counts the gaps. 5 ± 5 ms delay on every link, which
this kernel's missing sch_netem cannot give, by an nftables drop plus a
delaying relay in each host."""
import json
import os
import subprocess

from rigcommon.config import REPO_ROOT

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def start_spy(runs_dir, seconds: float) -> subprocess.Popen:
    """`rig spy --once` attached to the control host (tools/attach, the inner launcher's namespace)."""
    env = dict(os.environ, RIG_PIDFILE=str(runs_dir / "latest" / "rig.pid"), RIG_NETNS="distributed")
    return subprocess.Popen([str(REPO_ROOT / "tools" / "attach"), RIG, "spy", "--once", str(seconds), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def spy_gaps(spy: subprocess.Popen, timeout: float) -> dict[str, int]:
    out, err = spy.communicate(timeout=timeout)
    assert spy.returncode == 0, err
    return {row["channel"]: row["lost"] for row in json.loads(out)}


def test_ten_percent_lcm_loss_on_every_link(tmp_path, fault_row):
    out = tmp_path / "results.json"
    proc = subprocess.Popen([RIG, "run-distributed", "--rig", "powercube7", "--law", "ksom", "--task", "positioning",
                             "--link-loss", "0.1", "--runs-dir", str(tmp_path), "--no-report", "--json", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    # The spy listens over the whole run: started once the run folder (and its rig.pid) exists, for
    # longer than the run lasts. Started at "all processes running" for 3 s, it missed the whole
    # positioning when its own start-up took over 4 s on a loaded machine (2026-12-17: no ARM_STATUS seen).
    while "run folder" not in (line := proc.stdout.readline()):
        lines.append(line)
        assert line or proc.poll() is None, "".join(lines) + proc.stderr.read()
    spying = start_spy(tmp_path, seconds=40.0)
    stdout, stderr = proc.communicate(timeout=600)
    spy = spy_gaps(spying, timeout=100)
    r = json.loads(out.read_text())[0] if out.exists() else {}
    lost = r.get("messages_lost", {})
    gaps = sum(lost.values())
    spied = sum(v for k, v in spy.items() if k in ("ARM_STATUS", "SIM_TRUTH", "VISION_FEATURES"))
    final = r.get("final_error_px", float("nan"))
    local = lost.get("TARGET", 0) + lost.get("CONTROLLER_STATUS", 0)   # published and logged on the control host
    ok = (proc.returncode == 0 and final <= 0.1 and gaps > 0 and local == 0 and spied > 0
          and (r.get("max_joint_speed_ratio") or 2) <= 1)
    fault_row("LCM loss 10 % on every link", "three hosts; each drops 10 % of the packets it receives "
              "(nftables numgen), ksom positioning",
              "positioning converges; the control host's logger and `rig spy` count the gaps per channel",
              f"final {final:.3f} px; logger: {gaps} gaps "
              f"({', '.join(f'{k} {v}' for k, v in sorted(lost.items()) if v) or 'none'}); "
              f"spy over the run: {spied} gaps on ARM_STATUS, SIM_TRUTH, VISION_FEATURES", ok)
    assert proc.returncode == 0, stdout[-2000:] + stderr[-2000:]
    assert final <= 0.1 and gaps > 0 and local == 0 and spied > 0, (r, spy)


def test_five_ms_lcm_delay_on_every_link(tmp_path, fault_row):
    """5 ± 5 ms on every link without sch_netem: each host's LCM packets from the
    others are dropped by nftables and delivered again by rigtools.orchestration.delay_relay.
    The delay is checked twice: by the relays (held time) and by the control
    host's logger (publisher utime to arrival, links.md)."""
    out = tmp_path / "results.json"
    proc = subprocess.run([RIG, "run-distributed", "--rig", "powercube7", "--law", "ksom", "--task", "positioning",
                           "--link-delay", "5:5", "--runs-dir", str(tmp_path), "--no-report", "--json", str(out)],
                          capture_output=True, text=True, timeout=600)
    r = json.loads(out.read_text())[0] if out.exists() else {}
    final = r.get("final_error_px", float("nan"))
    relays = {p.stem: json.loads(p.read_text()) for p in tmp_path.glob("delay-*.json")}
    held = [s["delay_ms_p50"] for s in relays.values() if s["relayed"]]
    links = (tmp_path / "latest" / "links.md").read_text() if (tmp_path / "latest" / "links.md").exists() else ""
    # ARM_STATUS p50, publisher utime -> logger arrival: robot -> control against robot -> robot (no link)
    def p50_of(prefix):
        row = next((line for line in links.splitlines() if line.startswith(prefix)), "")
        return float(row.split("|")[5]) if row else float("nan")
    added = p50_of("| robot | control | ARM_STATUS") - p50_of("| robot | robot (same host) | ARM_STATUS")
    read_late = [s["read_late_ms_p99"] for s in relays.values() if s["relayed"]]
    # The delay, where it is applied: each relay holds a message U(0, 10) ms from the kernel's
    # receive stamp of its frame (measured p50 4.9-5.4 ms; bound: the median of U(0, 10) within
    # ±1 ms), so its own lateness in reading a frame (p99 0.2 ms idle, 1.6-4 ms on 2026-12-17 with
    # the host at half its speed) is inside the delay, not added to it. The logger on the control
    # host sees at least that delay on the robot -> control link (4 ms: the same bound). What it
    # sees on top is the machine's own transit under this load (three hosts' loggers, relays and
    # the rig on two cores): 0.5-1.5 ms on 2026-12-16, 3-30 ms on 2026-12-17; a wall-clock
    # figure of the machine, not of the relay, so it is reported in the row and not bounded here.
    ok = (proc.returncode == 0 and final <= 0.1 and len(held) == 3 and all(4.0 <= h <= 6.0 for h in held)
          and added >= 4.0 and (r.get("max_joint_speed_ratio") or 2) <= 1)
    fault_row("LCM delay 5 ± 5 ms on every link",
              "three hosts; each host's LCM packets from the others dropped (nftables) and re-delivered "
              "U(0, 10) ms after the kernel's receive stamp, in order (rigtools.orchestration.delay_relay; "
              "no sch_netem here), ksom positioning",
              "positioning converges; the logger sees the delay on every cross-host link",
              f"final {final:.3f} px; relays held p50 {', '.join(f'{h:.1f}' for h in held)} ms "
              f"(read p99 {max(read_late, default=float('nan')):.2f} ms late); "
              f"the robot → control link adds {added:.2f} ms (ARM_STATUS p50 at the control host's logger)", ok)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert final <= 0.1, r
    assert len(held) == 3 and all(4.0 <= h <= 6.0 for h in held), relays
    assert added >= 4.0, links
