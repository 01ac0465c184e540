"""rig decompress LOG.lcmlog.zst [-o OUT.lcmlog]: the plain LCM event log of a
compressed one, byte for byte what the logger received (for lcm-logplayer,
lcm-spy's log player or any LCM tool); `zstd -d LOG.lcmlog.zst` does the same.
rig compress LOG.lcmlog [-o OUT.lcmlog.zst] [--remove]: the other way, e.g.
for logs recorded with --raw or before logs were compressed."""
from __future__ import annotations

import sys
from pathlib import Path

from .logfile import DEFAULT_LEVEL, SUFFIX, compress, decompress, is_compressed, resolve_log


def add_arguments(parser) -> None:
    parser.add_argument("log", help="LCM event log (a run folder: its log)")
    parser.add_argument("-o", "--output", help="output file (default: beside the input, .zst added or removed)")
    parser.add_argument("--level", type=int, default=DEFAULT_LEVEL, help="compress: zstd level")
    parser.add_argument("--remove", action="store_true", help="delete the input once the output is written")


def run(args) -> int:
    src = resolve_log(args.log)
    packing = args.command == "compress"
    if packing == is_compressed(src):
        print(f"rig {args.command}: {src} is {'already' if packing else 'not'} compressed", file=sys.stderr)
        return 2
    if args.output:
        dst = Path(args.output)
    elif packing:
        dst = src.with_name(src.name + SUFFIX)
    else:
        dst = src.with_name(src.name[:-len(SUFFIX)] if src.name.endswith(SUFFIX) else src.name + ".lcmlog")
    if dst.resolve() == src.resolve():
        print(f"rig {args.command}: output {dst} is the input", file=sys.stderr)
        return 2
    n = compress(src, dst, args.level) if packing else decompress(src, dst)
    ratio = src.stat().st_size / max(1, dst.stat().st_size)
    print(f"rig {args.command}: {n} events, {src} ({src.stat().st_size / 1e6:.1f} MB) -> {dst} "
          f"({dst.stat().st_size / 1e6:.1f} MB, {ratio if packing else 1 / ratio:.1f}x compression)")
    if args.remove:
        src.unlink()
    return 0
