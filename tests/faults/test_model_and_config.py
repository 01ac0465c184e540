"""A KSOM model file that cannot be used (missing, unreadable, truncated,
wrong magic, trained for another rig configuration or lattice) and a bad
configuration (unknown key, wrong type, missing file): `controller` exits
non-zero naming the file and the problem, and `rig run` refuses before it
starts anything (no run folder, no PROCESS_STATUS on its bus)."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import time

import pytest

from rigcommon.config import REPO_ROOT, config_dir

from .monitor import Monitor, url

BUILD = REPO_ROOT / "build" / "controller_cpp"
CONTROLLER, KSOM_TRAIN = BUILD / "controller", BUILD / "ksom_train"
RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
RUN_PORT = 7684


def train(out, *extra, env=None):
    subprocess.run([str(KSOM_TRAIN), "--rig", "powercube7", "--patterns", "2000", "--quiet", "--out", str(out),
                    *extra], check=True, capture_output=True, env=env, timeout=120)
    return out


def config_copy(tmp_path, edit=None, remove=None):
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    if edit:                 # (file, regex of one line, replacement): the first match is replaced
        name, pattern, new = edit
        text, n = re.subn(pattern, new, (cfg / name).read_text(), count=1, flags=re.M)
        assert n == 1, (name, pattern)
        (cfg / name).write_text(text)
    if remove:
        (cfg / remove).unlink()
    return cfg


@pytest.fixture(scope="module")
def good_model(tmp_path_factory):
    return train(tmp_path_factory.mktemp("model") / "good.ksom")


def bad_model(kind, tmp_path, good):
    """(path, words the error must contain) of one kind of unusable model file."""
    path = tmp_path / f"{kind}.ksom"
    data = good.read_bytes()
    if kind == "missing":
        return path, ["cannot open", "No such file"]
    if kind == "unreadable (a directory)":
        path.mkdir()
        return path, ["cannot read", "Is a directory"]
    if kind == "truncated":
        path.write_bytes(data[:len(data) // 2])
        return path, ["checksum mismatch"]
    if kind == "wrong magic":
        path.write_bytes(b"NOTAKSOM" + data[8:])
        return path, ["bad magic"]
    if kind == "another rig configuration":
        env = {"RIG_CONFIG_DIR": str(config_copy(tmp_path, ("rigs/powercube7.yaml", r"^rig: powercube7.*$",
                                                            "rig: powercube7  # another camera placement")))}
        return train(path, env={**os.environ, **env}), ["config hash", "retrain"]
    if kind == "another lattice (5x5x5)":
        return train(path, "--lattice", "5,5,5"), ["5x5x5", "7x7x7"]
    raise ValueError(kind)


MODELS = ["missing", "unreadable (a directory)", "truncated", "wrong magic", "another rig configuration",
          "another lattice (5x5x5)"]
INJECTED = {"unknown key": "with a line `kpp: 1.0` added (a setting the controller does not have)",
            "missing key": "with `kp:` renamed `kpp:` (a typo: the required `kp` is missing)",
            "wrong type": "with `kp: fast`",
            "missing file": "without controller.yaml",
            "rig run --model <wrong magic>": "`rig run --law ksom --model <file>`, <file> a model whose first 8 "
                                             "bytes are not KSOMMODL",
            "rig run with an unknown key in controller.yaml": "`rig run --law ibvs-global` with RIG_CONFIG_DIR=<config>: "
                                                              "controller.yaml with a line `kpp: 1.0` added",
            "rig run with a wrong type in bridge.yaml": "`rig run --law ibvs-global` with RIG_CONFIG_DIR=<config>: "
                                                        "bridge.yaml `cycle_hz: [100]`"}
CONFIGS = {  # case -> (edit or removal of the config copy, words the error must contain)
    "unknown key": ({"edit": ("controller.yaml", r"^(  kp: .*)$", r"\1\n  kpp: 1.0")},
                    ["controller.yaml", "kpp", "unknown key"]),
    "missing key": ({"edit": ("controller.yaml", r"^  kp: .*$", "  kpp: 1.0")},
                    ["controller.yaml", "powercube7.kp", "missing"]),
    "wrong type": ({"edit": ("controller.yaml", r"^  kp: .*$", "  kp: fast")}, ["controller.yaml", "powercube7.kp"]),
    "missing file": ({"remove": "controller.yaml"}, ["controller.yaml", "no such config file"]),
}


def run_controller(args, env=None):
    t0 = time.monotonic()
    out = subprocess.run([str(CONTROLLER), "--rig", "powercube7", *args, "--lcm-url", url(RUN_PORT)],
                         capture_output=True, text=True, timeout=30, env=env)
    return out, time.monotonic() - t0


def last_line(text, **names):
    """The error line, with the test's temporary paths shown as <name>."""
    line = (text.strip().splitlines() or [""])[-1].strip()
    for name, path in names.items():
        line = line.replace(str(path), f"<{name}>")
    return line if len(line) <= 200 else line[:197] + "..."


@pytest.mark.parametrize("kind", MODELS)
def test_controller_refuses_a_bad_model(kind, good_model, tmp_path, fault_row):
    path, words = bad_model(kind, tmp_path, good_model)
    out, seconds = run_controller(["--law", "ksom", "--model", str(path)])
    ok = out.returncode != 0 and str(path) in out.stderr and all(w in out.stderr for w in words)
    fault_row(f"KSOM model: {kind}", f"controller --law ksom --model <{kind}>",
              f"exit {out.returncode}: {last_line(out.stderr, file=path)}",
              f"exit status {out.returncode} after {seconds:.2f} s; message names the file"
              f"{' and ' + ', '.join(repr(w) for w in words) if ok else ' (expected ' + repr(words) + ')'}", ok)
    assert out.returncode != 0
    assert str(path) in out.stderr and all(w in out.stderr for w in words), out.stderr


def test_controller_ksom_needs_a_model(fault_row):
    """The model has one location, the one `rig run` passes: no default path in config."""
    out, seconds = run_controller(["--law", "ksom"])
    words = ["--model", "ksom_train"]
    ok = out.returncode == 2 and all(w in out.stderr for w in words)
    fault_row("KSOM model: not given", "controller --law ksom without --model",
              f"exit {out.returncode}: {last_line(out.stderr)}",
              f"exit status {out.returncode} after {seconds:.2f} s; message asks for --model", ok)
    assert out.returncode == 2 and all(w in out.stderr for w in words), out.stderr


@pytest.mark.parametrize("case", list(CONFIGS))
def test_controller_refuses_a_bad_config(case, tmp_path, fault_row):
    change, words = CONFIGS[case]
    cfg = config_copy(tmp_path, **change)
    out, seconds = run_controller(["--law", "ibvs-global"], env={**os.environ, "RIG_CONFIG_DIR": str(cfg)})
    ok = out.returncode != 0 and all(w in out.stderr for w in words)
    fault_row(f"config: controller.yaml {case}", f"controller --rig powercube7 --law ibvs-global with "
              f"RIG_CONFIG_DIR=<config>, a copy of config/ {INJECTED[case]}",
              f"exit {out.returncode}: {last_line(out.stderr, config=cfg)}",
              f"exit status {out.returncode} after {seconds:.2f} s; message names the file and the problem", ok)
    assert out.returncode != 0 and all(w in out.stderr for w in words), out.stderr


RUNS = {  # case -> (extra rig run arguments, config change, words the error must contain)
    "rig run --model <wrong magic>": ("magic", None, ["bad magic", "nothing started"]),
    "rig run with an unknown key in controller.yaml": (None, {"edit": ("controller.yaml", r"^(  kp: .*)$",
                                                                       r"\1\n  kpp: 1.0")},
                                                       ["kpp", "unknown key"]),
    "rig run with a wrong type in bridge.yaml": (None, {"edit": ("bridge.yaml", r"^  cycle_hz: .*$", "  cycle_hz: [100]")},
                                                 ["bridge.yaml"]),
}


@pytest.mark.parametrize("case", list(RUNS))
def test_rig_run_starts_nothing_on_a_bad_model_or_config(case, good_model, tmp_path, fault_row):
    model, change, words = RUNS[case]
    env = dict(os.environ)
    argv = [RIG, "run", "--rig", "powercube7", "--task", "positioning", "--no-report",
            "--runs-dir", str(tmp_path / "runs"), "--lcm-url", url(RUN_PORT)]
    if model:
        path = tmp_path / "bad.ksom"
        path.write_bytes(b"NOTAKSOM" + good_model.read_bytes()[8:])
        argv += ["--law", "ksom", "--model", str(path)]
    else:
        argv += ["--law", "ibvs-global"]
        env["RIG_CONFIG_DIR"] = str(config_copy(tmp_path, **change))
    mon = Monitor(url(RUN_PORT))
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    while proc.poll() is None and time.monotonic() - t0 < 60:
        mon.spin(0.05)
    if proc.poll() is None:
        proc.kill()
    stdout, stderr = proc.communicate()
    seconds = time.monotonic() - t0
    mon.spin(0.2)
    started = sorted(mon.status)
    runs = sorted(p.name for p in (tmp_path / "runs").glob("*")) if (tmp_path / "runs").exists() else []
    ok = proc.returncode not in (0, None) and not started and not runs and all(w in stderr for w in words)
    fault_row(f"config: {case}", INJECTED[case],
              f"exit {proc.returncode} before starting anything: "
              f"{last_line(stderr, file=tmp_path / 'bad.ksom', config=tmp_path / 'config')}",
              f"exit status {proc.returncode} after {seconds:.1f} s; PROCESS_STATUS seen from {started or 'nobody'}; "
              f"run folders: {runs or 'none'}", ok)
    assert proc.returncode not in (0, None), stdout[-2000:] + stderr[-2000:]
    assert not started and not runs
    assert all(w in stderr for w in words), stderr
