"""rig spy: a terminal lcm-spy for the rig. Up/Down select a channel, Space
freezes the view, q quits. `--once S` prints the table after S seconds instead
(for scripts and logs). `--log LOG` prints the same table for a recorded
log (plain or compressed) over its whole length, without opening LCM."""
from __future__ import annotations

import curses
import json
import sys
import time

import lcm

from rigcommon.config import lcm_url
from rigcommon.netns import require_isolated

from ..messages import read_log
from .spy_model import ChannelView, SpyModel, format_table, message_fields


def add_arguments(parser) -> None:
    parser.add_argument("--lcm-url", help="bus (default: LCM_DEFAULT_URL or config/transport.yaml)")
    parser.add_argument("-c", "--channels", default=".*", help="channel regex")
    parser.add_argument("--once", type=float, metavar="S", help="listen S seconds, print the table and exit")
    parser.add_argument("--json", action="store_true", help="with --once or --log: print JSON rows")
    parser.add_argument("--log", metavar="LOG", help="statistics of a recorded log (.lcmlog or .lcmlog.zst, "
                                                     "or a run folder) instead of the live bus")


def listen(url: str, channels: str) -> tuple[lcm.LCM, SpyModel]:
    lc = lcm.LCM(url)
    model = SpyModel()
    sub = lc.subscribe(channels, lambda ch, data: model.add(ch, data, time.monotonic()))
    sub.set_queue_capacity(10000)
    return lc, model


def log_rows(path, channels: str = ".*") -> list[dict]:
    """Per channel over the whole log: count, mean rate, min/max interval,
    mean bandwidth, sequence gaps, undecodable messages, latest message."""
    model = SpyModel()
    first = {}
    for event in read_log(path, channels):
        t = event.timestamp / 1e6
        view = model.channels.get(event.channel)
        if view is None:
            first[event.channel], view = (t, [None, None, 0]), model.channels.setdefault(
                event.channel, ChannelView(event.channel))
        stats = first[event.channel][1]        # min interval, max interval, bytes
        if view.last_time is not None:
            dt = t - view.last_time
            stats[0] = dt if stats[0] is None else min(stats[0], dt)
            stats[1] = dt if stats[1] is None else max(stats[1], dt)
        stats[2] += len(event.data)
        view.add(event.data, t)
        view.arrivals.clear()                  # whole-log figures below, not a window
    rows = []
    for name in sorted(model.channels):
        view, (t0, (mn, mx, nbytes)) = model.channels[name], first[name]
        span = view.last_time - t0
        rows.append({"channel": name, "type": view.type_name, "count": view.count,
                     "hz": (view.count - 1) / span if span > 0 else 0.0,
                     "min_ms": None if mn is None else 1e3 * mn, "max_ms": None if mx is None else 1e3 * mx,
                     "kbps": nbytes * 8 / 1e3 / span if span > 0 else 0.0, "lost": view.seq.lost,
                     "undecodable": view.undecodable, "stale": False, "age_s": None})
    return rows


def run(args) -> int:
    if args.log:
        rows = log_rows(args.log, args.channels)
        print(json.dumps(rows, indent=1) if args.json else "\n".join(format_table(rows)))
        return 0
    url = lcm_url(args.lcm_url)
    if url.startswith("udpm://"):
        require_isolated("rig spy")
    lc, model = listen(url, args.channels)
    if args.once is not None:
        end = time.monotonic() + args.once
        while (left := end - time.monotonic()) > 0:
            lc.handle_timeout(max(1, int(left * 1000)))
        rows = model.rows(time.monotonic())
        print(json.dumps(rows, indent=1) if args.json else "\n".join(format_table(rows)))
        return 0
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        print("rig spy: the live view needs a terminal; use --once S [--json] otherwise", file=sys.stderr)
        return 2
    curses.wrapper(lambda screen: ui(screen, lc, model))
    return 0


def ui(screen, lc: lcm.LCM, model: SpyModel) -> None:
    curses.curs_set(0)
    curses.use_default_colors()
    curses.init_pair(1, curses.COLOR_RED, -1)
    screen.timeout(0)
    selected, frozen, shown, details, last_draw = 0, False, [], {}, 0.0
    while True:
        lc.handle_timeout(20)
        key = screen.getch()
        if key in (ord("q"), 27):
            return
        if key == curses.KEY_DOWN:
            selected += 1
        elif key == curses.KEY_UP:
            selected = max(0, selected - 1)
        elif key == ord(" "):
            frozen = not frozen
        now = time.monotonic()
        if now - last_draw < 0.25 and key == -1:
            continue
        last_draw = now
        if not frozen:
            shown = model.rows(now)
            details = {name: (view.type_name, message_fields(view.last_message) if view.last_message else [])
                       for name, view in model.channels.items()}
        draw(screen, shown, details, min(selected, max(len(shown) - 1, 0)), frozen)


def draw(screen, rows, details, selected, frozen) -> None:
    screen.erase()
    height, width = screen.getmaxyx()
    title = "rig spy — Up/Down select, Space " + ("unfreeze (FROZEN)" if frozen else "freeze") + ", q quit"
    screen.addnstr(0, 0, title, width - 1, curses.A_BOLD)
    for i, line in enumerate(format_table(rows)):
        if i + 2 >= height:
            break
        attr = curses.A_REVERSE if i - 1 == selected else 0
        if i > 0 and rows[i - 1]["stale"]:
            attr |= curses.color_pair(1)
        screen.addnstr(i + 2, 0, line, width - 1, attr)
    if rows:
        name = rows[selected]["channel"]
        type_name, fields = details[name]
        y = len(rows) + 4
        screen.addnstr(y, 0, f"{name}: {type_name}", width - 1, curses.A_BOLD)
        for j, (field, value) in enumerate(fields):
            if y + 1 + j >= height:
                break
            screen.addnstr(y + 1 + j, 2, f"{field:<22} {value}", width - 3)
    screen.refresh()
