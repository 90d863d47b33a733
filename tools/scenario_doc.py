"""Regenerate the key tables of docs/scenario.md from the scenario schema (src/airground/scenario.py).

    python tools/scenario_doc.py          # rewrite the tables between the <!-- keys --> markers
    python tools/scenario_doc.py --check  # exit 1 if the page is out of date
"""

import argparse
import inspect
import sys
from dataclasses import MISSING, fields
from pathlib import Path

from airground.scenario import LISTS, SECTIONS, Obstacle

PAGE = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"
START, END = "<!-- keys -->", "<!-- /keys -->"


def _default(f) -> str:
    d = f.default_factory() if f.default_factory is not MISSING else f.default
    if d is MISSING:
        return "required"
    if d is None:
        return "see meaning"
    if isinstance(d, tuple):
        return f"`{list(d)}`"
    if isinstance(d, str):
        return f'`"{d}"`'
    if isinstance(d, float):
        return f"`{d:g}`"
    return f"`{d}`"


def _allowed(meta) -> str:
    parts = [f"{op} {meta[k]:g}" for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
             if meta.get(k) is not None]
    if meta.get("bound"):
        parts.append(f"each within +-{meta['bound'][0]:g}")
    if meta.get("choices"):
        parts.append(" or ".join(f'`"{c}"`' for c in meta["choices"]))
    return ", ".join(parts)


def tables() -> str:
    out = []
    for name, cls in [*SECTIONS.items(), *((f"[{k}]", v) for k, v in LISTS.items()), ("[obstacles]", Obstacle)]:
        out.append(f"## [{name}]\n")
        doc = inspect.cleandoc(cls.__doc__ or "")
        if doc and not doc.startswith(cls.__name__ + "("):
            out.append(doc + "\n")
        out.append("| key | default | allowed | meaning |\n| --- | --- | --- | --- |")
        out += [f"| `{f.name}` | {_default(f)} | {_allowed(f.metadata)} | {f.metadata['doc']} |" for f in fields(cls)]
        out.append("")
    return "\n".join(out)


def render(text: str) -> str:
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{tables()}{END}{tail}"


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is out of date, and write nothing")
    args = ap.parse_args()
    text = PAGE.read_text()
    new = render(text)
    if args.check:
        sys.exit(0 if new == text else 1)
    PAGE.write_text(new)
