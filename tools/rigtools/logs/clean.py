"""rig clean --keep N: delete old run folders (runs/<YYYYmmdd-HHMMSS>), keeping
the newest N, the one `runs/latest` points to and any whose rig is still
running (its rig.pid alive). Only folders named as `rig run` names them are
touched; runs/index.html is rewritten afterwards."""
from __future__ import annotations

import os
import re
import shutil
import sys
from pathlib import Path

from rigcommon.config import REPO_ROOT

RUN_NAME = re.compile(r"\d{8}-\d{6}x*")


def add_arguments(parser) -> None:
    parser.add_argument("--keep", type=int, required=True, metavar="N", help="run folders to keep (newest first)")
    parser.add_argument("--runs-dir", default=str(REPO_ROOT / "runs"), help="folder of the run folders")
    parser.add_argument("--dry-run", action="store_true", help="only print what would be deleted")


def run_folders(runs_dir: Path) -> list[Path]:
    """Run folders, oldest first (their names are their start times)."""
    if not runs_dir.is_dir():
        return []
    return sorted(p for p in runs_dir.iterdir() if p.is_dir() and not p.is_symlink() and RUN_NAME.fullmatch(p.name))


def alive(run_dir: Path) -> bool:
    pid_file = run_dir / "rig.pid"
    try:
        pid = int(pid_file.read_text().strip())
    except (OSError, ValueError):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def prune(runs_dir: Path, keep: int, dry_run: bool = False) -> tuple[list[Path], int]:
    """Deletes what is beyond the newest `keep`; returns (deleted, bytes freed)."""
    folders = run_folders(runs_dir)
    latest = (runs_dir / "latest").resolve() if (runs_dir / "latest").is_symlink() else None
    old = folders[:max(0, len(folders) - keep)]
    deleted, freed = [], 0
    for folder in old:
        if folder.resolve() == latest or alive(folder):
            continue
        freed += sum(f.stat().st_size for f in folder.rglob("*") if f.is_file() and not f.is_symlink())
        if not dry_run:
            shutil.rmtree(folder)
        deleted.append(folder)
    return deleted, freed


def run(args) -> int:
    if args.keep < 0:
        print("rig clean: --keep must be >= 0", file=sys.stderr)
        return 2
    runs_dir = Path(args.runs_dir)
    deleted, freed = prune(runs_dir, args.keep, args.dry_run)
    for folder in deleted:
        print(("would delete " if args.dry_run else "deleted ") + str(folder))
    kept = len(run_folders(runs_dir))
    print(f"rig clean: {'would free' if args.dry_run else 'freed'} {freed / 1e6:.1f} MB in {len(deleted)} run "
          f"folders; {kept} left in {runs_dir}")
    if not args.dry_run and runs_dir.is_dir():
        from ..scoring.html_report import write_index
        write_index(runs_dir)
    return 0
