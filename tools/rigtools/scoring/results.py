"""The results table, with the papers' numbers beside ours and a legend of
what each figure means (the definitions are in `scores`)."""
from __future__ import annotations

import textwrap

from .scores import LEGEND, VERSION


COLUMNS = [("task", "task", "{}"), ("law", "law", "{}"), ("final_error_px", "final px", "{:.3f}"),
           ("rms_error_px", "rms px", "{:.3f}"), ("rms_error_mm", "rms mm", "{:.2f}"),
           ("max_error_px", "max px", "{:.2f}"), ("settle_time_s", "settle s", "{:.2f}"),
           ("min_joint_limit_margin_rad", "limit margin rad", "{:.3f}"),
           ("max_joint_speed_ratio", "speed/limit", "{:.2f}")]


def fmt(value, spec):
    return "-" if value is None else spec.format(value)


def paper_line(result, rig) -> str:
    paper = rig.tasks.get(result["task"], {}).get("paper")
    if not paper:
        return ""
    return "  paper: " + ", ".join(f"{k} {v}" for k, v in paper.items())


def legend(results: list[dict]) -> list[str]:
    """One line per figure the table shows (and the square waves' figures when
    there are any), from scores.LEGEND."""
    keys = ["error"] + [key for key, _, _ in COLUMNS if key in LEGEND]
    if any("steady_state_error_px" in r for r in results):
        keys.append("steady_state_error_px")
    old = [r["task"] for r in results if r.get("scores") != VERSION]
    note = [f"(NB: {', '.join(old)} scored by an older rig, whose definitions differ: see tools/rigtools/scoring/scores.py)"]
    return [LEGEND[k] for k in keys] + (note if old else [])


def limit_violations(result: dict) -> list[str]:
    """What crossed a Table 1 limit in this task, if anything."""
    out = []
    margin, speed = result.get("min_joint_limit_margin_rad"), result.get("max_joint_speed_ratio")
    if margin is not None and margin <= 0:
        out.append(f"joint limit crossed by {-margin:.3f} rad")
    if speed is not None and speed > 1:
        out.append(f"joint speed {speed:.2f}x its limit")
    return out


def print_results(results: list[dict], rig) -> None:
    widths = [max(len(title), 8) for _, title, _ in COLUMNS]
    print("  ".join(title.rjust(w) for (_, title, _), w in zip(COLUMNS, widths)))
    for r in results:
        print("  ".join(fmt(r.get(key), spec).rjust(w) for (key, _, spec), w in zip(COLUMNS, widths)))
        extra = paper_line(r, rig)
        if "steady_state_error_px" in r:
            extra += (f"  steady-state {fmt(r['steady_state_error_px'], '{:.2f}')} px, rise "
                      f"{fmt(r['rise_time_s'], '{:.2f}')} s, overshoot {fmt(r['overshoot_px'], '{:.2f}')} px")
        lost = {k: v for k, v in r.get("messages_lost", {}).items() if v}
        if lost:
            extra += f"  lost: {lost}"
        if extra:
            print(extra)
        for problem in limit_violations(r):
            print(f"  LIMIT VIOLATION in {r['task']}: {problem}")
        timing = r.get("timing")
        if timing is not None and not timing["valid"]:
            print(f"  INVALID {r['task']}: not a real-time measurement: " + "; ".join(timing["invalid_reasons"]))
    details = sorted({r["law_detail"] for r in results if r.get("law_detail")})
    for detail in details:
        print(f"  controller: {detail}")
    timed = [r["timing"] for r in results if r.get("timing")]
    if timed:
        rates = {}
        for t in timed:
            for ch, hz in t["camera_hz"].items():
                rates[ch] = min(rates.get(ch, hz), hz)
        ages = [t["position_age_p99_ms"] for t in timed if t["position_age_p99_ms"] is not None]
        print("  timing (from the log): cameras " + ", ".join(f"{ch} {hz:.1f} Hz" for ch, hz in rates.items())
              + (f"; ARM_STATUS position age p99 {max(ages):.1f} ms" if ages else "")
              + f"; STALE statuses {sum(t['status_stale'] for t in timed)}"
              + f"; simulator lag events {sum(t['sim_lag_events'] for t in timed)}"
              + f"; machine stalls {sum(t.get('machine_stalls', 0) for t in timed)}")
    print("  what the figures mean:")
    for line in legend(results):
        print(textwrap.fill(line, 110, initial_indent="    ", subsequent_indent="      "))
