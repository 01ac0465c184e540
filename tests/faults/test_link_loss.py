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


def spy_gaps(runs_dir, seconds=3.0) -> dict[str, int]:
    """`rig spy --once` attached to the control host (tools/attach, the inner launcher's namespace)."""
    env = dict(os.environ, RIG_PIDFILE=str(runs_dir / "latest" / "rig.pid"), RIG_NETNS="distributed")
    out = subprocess.run([str(REPO_ROOT / "tools" / "attach"), RIG, "spy", "--once", str(seconds), "--json"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    return {row["channel"]: row["lost"] for row in json.loads(out.stdout)}


def test_ten_percent_lcm_loss_on_every_link(tmp_path, fault_row):
    out = tmp_path / "results.json"
    proc = subprocess.Popen([RIG, "run-distributed", "--rig", "powercube7", "--law", "ksom", "--task", "positioning",
                             "--link-loss", "0.1", "--runs-dir", str(tmp_path), "--no-report", "--json", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    # the spy listens for 3 s from the moment the rig is up (positioning may be over 4 s after "scored")
    while "all processes running" not in (line := proc.stdout.readline()):
        lines.append(line)
        assert line or proc.poll() is None, "".join(lines) + proc.stderr.read()
    spy = spy_gaps(tmp_path)
    stdout, stderr = proc.communicate(timeout=600)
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
              f"spy over 3 s: {spied} gaps on ARM_STATUS, SIM_TRUTH, VISION_FEATURES", ok)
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
    # Measured: relays hold p50 5.0-5.1 ms (U(0, 10) ms); the link adds 5.5-6.5 ms at the logger (the
    # relay's own wake-up and send on a loaded 2-core machine on top). Bounds: the median of U(0, 10)
    # within ±1 ms, and what the logger sees no less than that and at most 3 ms more.
    ok = (proc.returncode == 0 and final <= 0.1 and len(held) == 3 and all(4.0 <= h <= 6.0 for h in held)
          and 4.0 <= added <= 8.0 and (r.get("max_joint_speed_ratio") or 2) <= 1)
    fault_row("LCM delay 5 ± 5 ms on every link",
              "three hosts; each host's LCM packets from the others dropped (nftables) and re-delivered "
              "after U(0, 10) ms in order (rigtools.orchestration.delay_relay; no sch_netem here), ksom positioning",
              "positioning converges; the logger sees the delay on every cross-host link",
              f"final {final:.3f} px; relays held p50 {', '.join(f'{h:.1f}' for h in held)} ms; "
              f"the robot → control link adds {added:.2f} ms (ARM_STATUS p50 at the control host's logger)", ok)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert final <= 0.1, r
    assert len(held) == 3 and all(4.0 <= h <= 6.0 for h in held), relays
    assert 4.0 <= added <= 8.0, links
