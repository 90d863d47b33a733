"""Figures, animation, HTML report and robotics log formats (MCAP, Rerun) of a run: they only read a SimResult."""

from .animation import write_animation
from .figures import FIGURES, write_figures
from .html import write_report
from .mcap_log import write_mcap
from .rerun_log import write_rerun

__all__ = ["FIGURES", "write_figures", "write_animation", "write_report", "write_mcap", "write_rerun"]
