"""Render the comparison tables of ``benchmarks/README.md`` from ``benchmarks/results/*.json``.

    python benchmarks/render.py [--results DIR] [--readme PATH]

Everything between the markers ``<!-- results:begin -->`` and ``<!-- results:end -->`` is
replaced (the markers are appended if missing); the rest of the README is left alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path[:] = [p for p in sys.path if Path(p).resolve() != Path(__file__).resolve().parent]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.common import README, RESULTS_DIR

BEGIN = "<!-- results:begin -->"
END = "<!-- results:end -->"
ORDER = ("panda", "iiwa14", "ur5e", "scaling")
#: Targets of issue 2/5 for the panda scenario.
TARGET_US = 40.0
TARGET_RATIO = 0.25


def _f(x: Any, digits: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}f}"


def _ratio(x: Any) -> str:
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.2f}×" if x < 10 else f"{x:.0f}×"


def load(results: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for path in sorted(results.glob("*.json")):
        if path.stem == "tick_paths":  # its own block (render_tick_paths)
            continue
        data = json.loads(path.read_text())
        out[data.get("scenario", path.stem)] = data
    return out


def machine_section(data: dict[str, Any]) -> list[str]:
    m = data["machine"]
    v = m["versions"]
    libs = ", ".join(f"{k} {v[k]}" for k in ("qpkin", "mink", "pink", "placo") if v.get(k))
    deps = ", ".join(f"{k} {v[k]}" for k in ("pinocchio", "mujoco", "numpy", "daqp", "proxsuite",
                                             "osqp", "quadprog", "qpsolvers") if v.get(k))
    return [
        f"Measured on **{m['cpu']}**, {m['cores']} cores ({m['cores_usable']} usable), "
        f"{m['platform']}, Python {m['python']}; load average at start "
        f"{' / '.join(str(x) for x in m['loadavg_at_start'])}. Mode `{data['mode']}`, "
        f"command `{data['command']}`, {data.get('date_utc', '')}.",
        "",
        f"Libraries: {libs}. Under them: {deps}.",
        "",
    ]


def variant_table(data: dict[str, Any]) -> list[str]:
    lines = [
        "| variant | solver | feedforward | median µs | p99 µs | × mink | pos RMS mm "
        "| pos max mm | rot max mrad | note |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in data["variants"]:
        if "timing" not in r:
            lines.append(f"| {r['label']} | | | | | | | | | {r.get('skipped', '')} |")
            continue
        d, t, e = r["describe"], r["timing"], r["tracking"]
        note = []
        if r.get("failure"):
            note.append(f"failed: {r['failure'][:80]}")
        if r["library"] == "placo" and "native" in str(d.get("gain")):
            note.append("K = 1/Δt (placo's own)")
        if "posture_error_final_rad" in r and data.get("posture", {}) and \
                data["posture"].get("null_space"):
            note.append(f"posture err {r['posture_error_final_rad']:.3f} rad")
        lines.append(
            f"| {r['label']} | {d.get('solver', '')} | {'yes' if d.get('feedforward') else 'no'} "
            f"| {_f(t['median_us'])} | {_f(t['p99_us'])} | {_ratio(r.get('ratio_to_mink'))} "
            f"| {_f(e['pos_rms_mm'], 3)} | {_f(e['pos_max_mm'], 3)} | {_f(e['rot_max_mrad'], 3)} "
            f"| {'; '.join(note)} |"
        )
    return lines


def ratio_line(data: dict[str, Any]) -> str:
    r = data.get("ratios", {})
    parts = [f"{k.split('/', 1)[1]} {_ratio(v)}" for k, v in r.items()]
    return "qpkin's median tick relative to: " + ", ".join(parts) + "." if parts else ""


def split_table(data: dict[str, Any]) -> list[str]:
    rows = [r for r in data["variants"] if r.get("split_us")]
    if not rows:
        return []
    lines = [
        "| variant | tasks | limits | solve | post | other | tick median |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        s = r["split_us"]
        lines.append(
            f"| {r['label']} | {_f(s.get('tasks'))} | {_f(s.get('limits'))} "
            f"| {_f(s.get('solve'))} | {_f(s.get('post'))} | {_f(s.get('other'))} "
            f"| {_f(r['timing']['median_us'])} |"
        )
    return lines


def headline(data: dict[str, Any]) -> list[str]:
    med = {r["label"]: r["timing"]["median_us"] for r in data["variants"] if "timing" in r}
    q, mink = med.get("qpkin"), med.get("mink")
    if not q:
        return []
    out = [f"**qpkin: {_f(q)} µs median** (target ≤ {TARGET_US:.0f} µs: "
           + ("met" if q <= TARGET_US else f"missed by {q / TARGET_US:.1f}×") + ")"]
    if mink:
        ratio = q / mink
        out[0] += (f"; {ratio:.2f}× mink (target ≤ {TARGET_RATIO}×: "
                   + ("met" if ratio <= TARGET_RATIO else f"missed by {ratio / TARGET_RATIO:.1f}×")
                   + ").")
    return [*out, ""]


def scaling_section(data: dict[str, Any]) -> list[str]:
    cases = data.get("cases", [])
    if not cases:
        return []
    labels: list[str] = []
    for c in cases:
        for r in c["variants"]:
            if "timing" in r and r["label"] not in labels:
                labels.append(r["label"])
    lines = [
        "| joints | frame tasks | " + " | ".join(f"{lab} µs" for lab in labels)
        + " | qpkin / mink | qpkin split tasks/limits/solve/other |",
        "|---:|---:|" + "---:|" * len(labels) + "---:|---|",
    ]
    for c in cases:
        med = {r["label"]: r["timing"]["median_us"] for r in c["variants"] if "timing" in r}
        fails = {r["label"] for r in c["variants"] if r.get("failure")}
        cells = [(_f(med.get(lab)) + ("!" if lab in fails else "")) for lab in labels]
        q, mink = med.get("qpkin"), med.get("mink")
        split = next((r.get("split_us") for r in c["variants"] if r["label"] == "qpkin"), None)
        s = "/".join(_f(split.get(k), 0) for k in ("tasks", "limits", "solve", "other")) \
            if split else ""
        lines.append(
            f"| {c['info']['n_joints']} | {c['info']['n_tasks']} | " + " | ".join(cells)
            + f" | {_ratio(q / mink) if q and mink else '—'} | {s} |"
        )
    lines.append("")
    if any(r.get("failure") for c in cases for r in c["variants"]):
        lines += ["`!`: the variant stopped on an error (see the JSON).", ""]
    lines += ["Growth of the median with the chain (1 frame task):", ""]
    first = {c["info"]["n_joints"]: c for c in cases if c["info"]["n_tasks"] == min(
        cc["info"]["n_tasks"] for cc in cases)}
    sizes = sorted(first)
    for lo in sizes[:2] if len(sizes) > 2 else sizes[:1]:
        hi = sizes[-1]
        if lo == hi:
            continue
        growth = []
        for lab in labels:
            a = next((r for r in first[lo]["variants"] if r["label"] == lab and "timing" in r), None)
            b = next((r for r in first[hi]["variants"] if r["label"] == lab and "timing" in r), None)
            if a and b and a["timing"]["median_us"] and b["timing"]["median_us"]:
                growth.append(f"{lab} {b['timing']['median_us'] / a['timing']['median_us']:.1f}×")
        lines.append(f"- {lo} → {hi} joints: " + ", ".join(growth) + ".")
    return lines


def render_text(results: dict[str, dict[str, Any]]) -> str:
    lines: list[str] = [BEGIN, "", "_Generated by `benchmarks/render.py` from "
                        "`benchmarks/results/*.json`; do not edit by hand._", ""]
    first = next((results[k] for k in ORDER if k in results and "machine" in results[k]), None)
    if first is not None:
        lines += ["### Machine", "", *machine_section(first)]
    for name in ORDER:
        data = results.get(name)
        if data is None:
            continue
        if name == "scaling":
            lines += [f"### {data['title']}", "",
                      f"{data['ticks']} ticks per case (warm-up {data['warmup']}), "
                      "medians in µs.", ""]
            lines += [*scaling_section(data), ""]
            continue
        lines += [f"### {data['title']}", "",
                  f"{data['robot']} ({data['n_joints']} joints), Δt = {data['dt_s'] * 1e3:g} ms, "
                  f"K = {data['gain_per_s']:g}/s (α = K·Δt = {data['alpha_per_tick']:g} per tick "
                  f"for mink/pink/placo), {data['ticks']} ticks, warm-up {data['warmup']}, "
                  f"blocks of {data['block']} interleaved; tracking after "
                  f"{data['settle_ticks']} ticks.", ""]
        if name == "panda":
            lines += headline(data)
        lines += [*variant_table(data), ""]
        r = ratio_line(data)
        if r:
            lines += [r, ""]
        split = split_table(data)
        if split:
            lines += [f"Where qpkin's tick goes ({name}, medians in µs; `other` = set_target, "
                      "validation, the command and integration):", "", *split, ""]
    lines.append(END)
    return "\n".join(lines) + "\n"


#: Markers of the tick-paths block (benchmarks/tick_paths.py), in README.md, docs/performance.md
#: and benchmarks/README.md.
PATHS_BEGIN = "<!-- tick-paths:begin -->"
PATHS_END = "<!-- tick-paths:end -->"
#: The documents that carry the tick-paths block.
PATHS_DOCS = (README.parent.parent / "README.md", README.parent.parent / "docs" / "performance.md", README)
_CASE_TITLES = {
    "one_level": "one level (`benchmarks/tick.py`: frame + weighted posture, position + velocity limits)",
    "one_level_frame_speed": "one level + `FrameSpeedLimit` (6 inequality rows, not active)",
    "one_level_velocity_active": "one level, a velocity bound active on every tick",
    "panda_circle_served": "`panda_circle` as served (2 strict levels + acceleration limit)",
    "iiwa14_nullspace": "iiwa14, posture strictly in the null space of the tcp",
    "iiwa14_mink": "mink 1.3 (daqp), iiwa14 (posture weighted)",
    "one_level_mink": "mink 1.3 (daqp), the one-level problem",
}


def tick_paths_text(data: dict[str, Any]) -> str:
    """The tick-paths block: per case median/p99, the issue-9 ratios, the time to first command."""
    lines = [PATHS_BEGIN, "",
             "_Generated by `benchmarks/render.py` from `benchmarks/results/tick_paths.json` "
             f"(`{data['command']}`, {data['date_utc']}); do not edit by hand._", "",
             f"{data['ticks']} ticks per case, warm-up {data['warmup']}, every case interleaved in "
             f"blocks of {data['block']} in one process (Δt = 2 ms, daqp). Medians and p99 in µs; "
             "\"active\": ticks on which a bound or row held.", "",
             "| case | median | p99 | active |", "|---|---:|---:|---:|"]
    for name, c in data["cases"].items():
        t = c["timing"]
        lines.append(f"| {_CASE_TITLES.get(name, name)} | {_f(t['median_us'])} | {_f(t['p99_us'], 0)} "
                     f"| {100 * t.get('active_fraction', 0.0):.0f} % |")
    lines += ["", "| ratio of medians (same run) | measured | bound | |", "|---|---:|---:|---|"]
    for key, r in data["ratios"].items():
        verdict = "met" if r["met"] else "**missed**"
        lines.append(f"| {key} | {r['ratio']:.2f} | ≤ {r['bound']:g} | {verdict} |")
    st = data.get("startup")
    if st:
        lines += ["", "Time to the first command of `panda_circle` in a fresh process (import, "
                  "config, controller, first `step`), median of "
                  f"{len(st['cold'])} run(s), s:", "",
                  "| numba cache | process | import | build | first step |", "|---|---:|---:|---:|---:|"]
        for kind in ("cold", "warm"):
            m = st[f"{kind}_median"]
            lines.append(f"| {kind} | {m['process_s']:.2f} | {m['import_s']:.2f} | {m['build_s']:.2f} "
                         f"| {m['first_step_s']:.2f} |")
    lines += ["", PATHS_END]
    return "\n".join(lines)


def render_tick_paths(results_dir: Path = RESULTS_DIR, docs: Sequence[Path] = PATHS_DOCS) -> None:
    """Rewrite the tick-paths block of each document that has its markers."""
    path = Path(results_dir) / "tick_paths.json"
    if not path.is_file():
        return
    block = tick_paths_text(json.loads(path.read_text()))
    for doc in docs:
        text = doc.read_text() if doc.is_file() else ""
        if PATHS_BEGIN in text and PATHS_END in text:
            head, rest = text.split(PATHS_BEGIN, 1)
            _, tail = rest.split(PATHS_END, 1)
            doc.write_text(head + block + tail)


def render(results_dir: Path = RESULTS_DIR, readme: Path = README) -> str:
    """Rewrite the results block of ``readme`` from the JSON files; returns the block."""
    block = render_text(load(Path(results_dir)))
    text = readme.read_text() if readme.is_file() else "# qpkin benchmarks\n\n"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + block.rstrip("\n") + tail
    else:
        text = text.rstrip("\n") + "\n\n## Results\n\n" + block
    readme.write_text(text)
    return block


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, default=RESULTS_DIR)
    parser.add_argument("--readme", type=Path, default=README)
    args = parser.parse_args(argv)
    render(args.results, args.readme)
    render_tick_paths(args.results)
    print(f"rendered {args.readme} and the tick-paths blocks from {args.results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
