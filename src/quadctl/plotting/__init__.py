"""The paper's figures and animations; plots only read results, they never simulate.

`figures` builds Figs. 3-13 of Lee, Kim & Sastry (2009) and comparison figures as
`matplotlib.figure.Figure` objects on the Agg canvas (no pyplot state); `animate` writes a 3-D
GIF of a run; `style` holds the one plotting style, applied only inside `style.context()`;
`render` writes figure files fast (one layout per figure, several figures at once, unchanged
ones reused).

matplotlib is imported when a figure is first made or named here (``quadctl.plotting.states``),
not with the package: a process that only writes tables, or hands its figures to another
process (`render.Painter`), does not pay for it.
"""

from importlib import import_module

from quadctl.plotting.animate import animate

_FIGURES = ("PAPER_FIGURES", "compare_runs", "ground_effect", "inputs", "paper_figure",
            "paper_figure_build", "paper_figure_name", "path_3d", "run_figures", "save_figure",
            "signal", "slack", "states")

__all__ = ["PAPER_FIGURES", "animate", "compare_runs", "ground_effect", "inputs", "paper_figure",
           "paper_figure_build", "paper_figure_name", "path_3d", "run_figures", "save_figure",
           "signal", "slack", "states"]


def __getattr__(name):
    if name in _FIGURES:
        return getattr(import_module("quadctl.plotting.figures"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
