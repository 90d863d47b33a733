"""Figures, animation, HTML report and robotics log formats (MCAP, Rerun) of a run: they only read a SimResult.

The names below are imported on first use, so that a run without figures (or report.progress alone) does
not load matplotlib and ffmpeg."""

import importlib

_WHERE = {"FIGURES": "figures", "write_figures": "figures", "write_animation": "animation",
          "write_report": "html", "write_mcap": "mcap_log", "write_rerun": "rerun_log"}

__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
