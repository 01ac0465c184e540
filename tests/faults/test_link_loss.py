"""LCM loss on every link of the distributed rig (each host drops 10 % of the
packets it receives from the bridge, nftables): positioning still ends within
0.1 px, and the logger counts the gaps. Delay (netem) is blocked here: this
kernel has no sch_netem."""
import json
import os
import subprocess

import pytest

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
    while "[positioning] scored" not in (line := proc.stdout.readline()):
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


def test_lcm_delay_needs_netem(fault_row):
    probe = subprocess.run(["tc", "qdisc", "add", "dev", "lo", "root", "netem", "delay", "5ms", "5ms"],
                           capture_output=True, text=True)
    if probe.returncode == 0:
        subprocess.run(["tc", "qdisc", "del", "dev", "lo", "root"], capture_output=True)
        pytest.fail("sch_netem is available now: implement the 5 ± 5 ms delay case (Hosts.delay)")
    fault_row("LCM delay 5 ± 5 ms on every link", "tc netem delay 5ms 5ms in each host",
              "BLOCKED: this kernel has no sch_netem", f"tc: {probe.stderr.strip()}", False)
    pytest.skip("blocked: no sch_netem in this kernel (" + probe.stderr.strip() + ")")
