"""One self-contained HTML page of a results directory: scenario, final errors beside the paper's, figures, and
the animation (everything embedded as base64 data URIs)."""

import base64
from html import escape
from pathlib import Path

from ..metrics import published_pairs, summary
from ..sim.io import atomic_path, drawable, json_safe, load_result, read_summary
from .figures import FIGURES, write_figures
from .style import many

ANIMATIONS = (("mission.mp4", "video/mp4"), ("mission.gif", "image/gif"))
CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.7em; text-align: right; }
th { background: #f3f3f3; } td.name, th.name { text-align: left; }
figure { margin: 1.5em 0; } figure img, video, img.anim { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.95em; }
.tables { display: flex; flex-wrap: wrap; gap: 2em; }
.note { background: #fff4d6; border-left: 4px solid #e0a800; padding: 0.4em 0.8em; }
"""


def _caption(name: str) -> str:
    """A figure's caption: the first line of its plot function's docstring."""
    return FIGURES[name].__doc__.strip().splitlines()[0]


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _num(v, digits: int, key: str | None = None) -> str:
    """A table cell of number v with digits decimals; key names the summary.json value it shows."""
    attr = f' data-key="{escape(key)}"' if key else ""
    text = "&ndash;" if v is None else f"{v:.{digits}f}"
    return f"<td{attr}>{text}</td>"


def _table(header, rows) -> str:
    head = "".join(f'<th class="name">{escape(h)}</th>' if k == 0 else f"<th>{escape(h)}</th>"
                   for k, h in enumerate(header))
    return f"<table><tr>{head}</tr>" + "".join(f"<tr>{''.join(r)}</tr>" for r in rows) + "</table>"


def _name(s: str) -> str:
    return f'<td class="name">{escape(s)}</td>'


def _parameters(sc, s: dict) -> str:
    rows = [("scenario", sc.name), ("UGVs", str(sc.n_ugv)), ("seed", str(s["seed"])),
            ("target T (m)", f"({sc.target.position[0]:g}, {sc.target.position[1]:g})"),
            ("d_targ (m)", f"{sc.formation.d_targ:g}"),
            # the survivors' after failures (summary.json's, which every table below is measured against)
            ("d_neigh (m)", f"{sc.d_neigh if s['d_neigh'] is None else s['d_neigh']:.3f}"),
            ("d_relax (m)", f"{sc.formation.d_relax:g}"), ("spacing law", sc.formation.spacing),
            ("k_lin (1/s)", f"{sc.coordination.k_lin:g}"), ("collision avoidance", sc.avoidance.method),
            ("UGV v_max (m/s), w_max (rad/s)", f"{sc.ugv.v_max:g}, {sc.ugv.w_max:.4g}"),
            ("UAV start (m)", "(" + ", ".join(f"{v:g}" for v in sc.uav.position) + ")"),
            ("UAV altitude (m), parameters", f"{sc.uav.altitude:g}, {sc.uav.params}"),
            ("UAV broadcast rate (Hz), delay (s)", f"{sc.network.uav_rate_hz:g}, {sc.network.uav_delay_s:g}"),
            ("UGV-UGV delay (s)", f"{sc.network.ugv_delay_s:g}"),
            ("steps UAV, UGV (s)", f"{sc.sim.uav_dt:g}, {sc.sim.ugv_dt:g}")]
    if s.get("failures"):
        rows.append(("failures", ", ".join(f"{f['ugv']} at {f['at']:g} s" + ("" if f["failed"] else " (not reached)")
                                           for f in s["failures"])))
    return _table(["parameter", "value"], [[_name(k), f"<td>{escape(v)}</td>"] for k, v in rows])


def _outcome(s: dict) -> str:
    rows = [[_name("status"), f'<td data-key="status">{escape(s["status"])}</td>'],
            [_name("end time (s)"), _num(s["t_end"], 2, "t_end")],
            [_name("formation reached at (s)"), _num(s["t_formation"], 2, "t_formation")],
            [_name("UAV on target at (s)"), _num(s["t_uav_on_target"], 2, "t_uav_on_target")],
            [_name("earliest possible formation, t_bound (s)"), _num(s["t_bound"], 2, "t_bound")],
            [_name("formation / t_bound"), _num(s["t_done_over_t_bound"], 2, "t_done_over_t_bound")],
            [_name("minimum separation (m)"), _num(s["min_separation"], 3, "min_separation")],
            [_name("collisions"), f'<td data-key="collisions">{s["collisions"]}</td>'],
            [_name("UAV final position error (m)"), _num(s["uav_final_error"], 3, "uav_final_error")],
            [_name("max distance error (%)"), _num(s["max_distance_error_pct"], 2, "max_distance_error_pct")],
            [_name("max neighbour error (%)"), _num(s["max_neighbour_error_pct"], 2, "max_neighbour_error_pct")],
            [_name("mean neighbour error (%)"), _num(s["mean_neighbour_error_pct"], 2, "mean_neighbour_error_pct")],
            [_name("max heading error (deg)"), _num(s["max_heading_error_deg"], 2, "max_heading_error_deg")]]
    return _table(["outcome", "value"], rows)


def _errors(sc, s: dict) -> str:
    """Tables of final distance errors (ours from summary.json, the paper's from the scenario file, matched by
    UGV name and by pair label)."""
    paper = sc.paper
    rows = []
    for k, d in enumerate(s["distance_to_target"]):
        i = int(d["ugv"][1:]) - 1
        pa = paper.distance_actual[i] if i < len(paper.distance_actual) else None
        key = f"distance_to_target.{k}"
        rows.append([_name(d["ugv"]), _num(d["desired"], 3, key + ".desired"), _num(d["actual"], 3, key + ".actual"),
                     _num(d["error_pct"], 2, key + ".error_pct"), _num(pa, 3)])
    distance = _table(["UGV", "desired (m)", "actual (m)", "error (%)", "paper actual (m)"], rows)
    published = published_pairs(paper)
    rows = []
    for k, n in enumerate(s["neighbour_distance"]):
        _, pa, pe = published.pop(frozenset(n["pair"]), (None, None, None))
        key = f"neighbour_distance.{k}"
        rows.append([_name("-".join(n["pair"])), _num(n["desired"], 3, key + ".desired"),
                     _num(n["actual"], 3, key + ".actual"), _num(n["error_pct"], 2, key + ".error_pct"),
                     _num(pa, 2), _num(pe, 2)])
    # Pairs the paper lists that are not angular neighbours of our final formation.
    for label, pa, pe in published.values():
        rows.append([_name(f"{label} (paper only)"), _num(None, 3), _num(None, 3), _num(None, 2),
                     _num(pa, 2), _num(pe, 2)])
    neighbours = _table(["pair", "desired (m)", "actual (m)", "error (%)", "paper actual (m)", "paper error (%)"],
                        rows)
    rows = [[_name(h["ugv"]), _num(h["value"], 2, f"heading_error_deg.{k}.value")]
            for k, h in enumerate(s["heading_error_deg"])]
    headings = _table(["UGV", "heading error (deg)"], rows)
    facing = "against the target's motion" if s.get("heading_reference") == "motion" else "facing the target"
    source = f"<p>Paper's numbers: {escape(paper.source)}.</p>" if paper.source else (
        "<p>This scenario has no published numbers.</p>")
    if many(sc.n_ugv):  # a row per UGV: folded, under a line with the worst of them
        distance = _folded(distance, f"{len(s['distance_to_target'])} UGVs, largest error "
                           f"{s['max_distance_error_pct']:.2f} %")
        headings = _folded(headings, f"{len(s['heading_error_deg'])} UGVs, largest error "
                           f"{s['max_heading_error_deg']:.2f} deg")
        neighbours = _folded(neighbours, f"{len(s['neighbour_distance'])} pairs, largest error "
                             f"{s['max_neighbour_error_pct']:.2f} %, mean {s['mean_neighbour_error_pct']:.2f} %")
    return (f'<div class="tables"><div><h3>Distance to the target</h3>{distance}</div>'
            f"<div><h3>Heading error ({facing})</h3>{headings}</div></div>"
            f"<h3>Distance between angular neighbours</h3>{neighbours}{source}")


def _folded(table: str, summary: str) -> str:
    return f"<details><summary>{escape(summary)} (show every row)</summary>{table}</details>"


def write_report(run_dir) -> Path:
    """Write run_dir/index.html from the results directory (making missing figures); returns its path."""
    from ..check import disagreements

    d = Path(run_dir)
    full = load_result(d)
    # The numbers are recomputed from the logs (they equal summary.json's for a run that is not edited); a
    # diverged run is drawn up to its last finite state.
    s = json_safe(summary(full))
    wrong = disagreements(full, read_summary(d))
    result = drawable(full, d)
    sc = result.scenario
    missing = [name for name in FIGURES if not (d / f"{name}.png").is_file()]
    if missing:
        write_figures(result, d, missing)
    notes = []
    if result is not full:
        notes.append(f"The run {escape(full.status.label)} at t = {full.t_end:g} s; the figures show it up to t = "
                     f"{result.t_end:g} s, its last finite state.")
    notes += [f"Warning: {escape(text)}" for text in s["cautions"]]
    if wrong:
        notes.append("summary.json disagrees with the logs (the tables here are the logs'): "
                     + escape("; ".join(wrong)) + ".")
    parts = [f"<h1>airground run: {escape(sc.name)}</h1>", f"<p>{escape(sc.description)}</p>",
             *(f'<p class="note">{n}</p>' for n in notes),
             '<div class="tables"><div><h2>Parameters</h2>', _parameters(sc, s), "</div><div><h2>Outcome</h2>",
             _outcome(s), "</div></div>", "<h2>Final errors</h2>", _errors(sc, s)]
    for name, mime in ANIMATIONS:
        path = d / name
        if path.is_file():
            src = _data_uri(path, mime)
            media = (f'<video controls loop muted playsinline src="{src}"></video>' if mime.startswith("video")
                     else f'<img class="anim" alt="animation" src="{src}">')
            parts += ["<h2>Animation</h2>", f"<figure>{media}<figcaption>Top view: UGVs with headings and trails, "
                      "the UAV and its projection (the virtual leader), and the virtual leader the UGVs last "
                      "received (the broadcast delay shows as the dashed gap).</figcaption></figure>"]
            break
    parts.append("<h2>Figures</h2>")
    for name in FIGURES:
        parts.append(f'<figure id="{name}"><img alt="{name}" src="{_data_uri(d / f"{name}.png", "image/png")}">'
                     f"<figcaption>{escape(_caption(name))}</figcaption></figure>")
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>airground: {escape(sc.name)}</title><style>{CSS}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")
    return atomic_path(d / "index.html", lambda tmp: tmp.write_text(page, encoding="utf-8"))
