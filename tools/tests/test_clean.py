"""rig clean --keep N (issue 15 item 4): only run folders go, oldest first;
the newest N, the one runs/latest points to and a running one stay."""
import os
import subprocess

from rigcommon.config import REPO_ROOT

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def make_runs(runs, names):
    for name in names:
        (runs / name).mkdir(parents=True)
        (runs / name / "rig.lcmlog.zst").write_bytes(b"x" * 1000)


def test_keeps_the_newest_latest_and_running(tmp_path):
    runs = tmp_path / "runs"
    names = ["20261201-100000", "20261202-100000", "20261203-100000", "20261204-100000", "20261205-100000",
             "20261205-100000x"]
    make_runs(runs, names)
    (runs / "latest").symlink_to("20261202-100000")                  # what latest points to stays
    (runs / "20261201-100000" / "rig.pid").write_text(f"{os.getpid()}\n")   # a rig still running stays
    (runs / "notes").mkdir()                                            # not a run folder: never touched
    (runs / "results-old.json").write_text("{}")
    dry = subprocess.run([RIG, "clean", "--keep", "2", "--runs-dir", str(runs), "--dry-run"],
                         capture_output=True, text=True)
    assert dry.returncode == 0 and "would delete" in dry.stdout and (runs / "20261203-100000").exists()
    out = subprocess.run([RIG, "clean", "--keep", "2", "--runs-dir", str(runs)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    left = sorted(p.name for p in runs.iterdir())
    assert left == ["20261201-100000", "20261202-100000", "20261205-100000", "20261205-100000x", "index.html",
                    "latest", "notes", "results-old.json"], left
    assert "freed 0.0 MB in 2 run folders" in out.stdout
    index = (runs / "index.html").read_text()
    assert "20261205-100000x" in index and "20261203-100000" not in index


def test_keep_zero_and_bad_values(tmp_path):
    runs = tmp_path / "runs"
    make_runs(runs, ["20261201-100000", "20261202-100000"])
    assert subprocess.run([RIG, "clean", "--keep", "-1", "--runs-dir", str(runs)], capture_output=True).returncode == 2
    assert subprocess.run([RIG, "clean", "--keep", "0", "--runs-dir", str(runs)], capture_output=True).returncode == 0
    assert sorted(p.name for p in runs.iterdir()) == ["index.html"]


def test_reproduce_keeps_the_newest_run_with_compressed_logs_only(tmp_path):
    import gzip

    import lcm

    from rigtools.logs.logfile import is_compressed
    from rigtools.messages import read_log
    from rigtools.scoring.reproduce import keep_compressed

    label = tmp_path / "ksom-min-norm"
    make_runs(label, ["20261201-100000", "20261202-100000"])
    newest = label / "20261202-100000"
    (label / "latest").symlink_to(newest.name)
    log = lcm.EventLog(str(newest / "rig-control.lcmlog"), "w", overwrite=True)   # e.g. a --raw log
    for i in range(5):
        log.write_event(1000 + i, "TARGET", bytes([i]) * 40)
    log.close()
    (newest / "can.log").write_text("(0.0) vcan0 123#00\n" * 100)
    keep_compressed(label)
    assert sorted(p.name for p in label.iterdir()) == ["20261202-100000", "latest"]
    assert sorted(p.name for p in newest.iterdir()) == ["can.log.gz", "rig-control.lcmlog.zst", "rig.lcmlog.zst"]
    packed = newest / "rig-control.lcmlog.zst"
    assert is_compressed(packed) and [e.data for e in read_log(packed)] == [bytes([i]) * 40 for i in range(5)]
    assert gzip.open(newest / "can.log.gz", "rt").read() == "(0.0) vcan0 123#00\n" * 100
    keep_compressed(tmp_path / "never-ran")          # a run that made no folder
