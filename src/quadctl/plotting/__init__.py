"""The paper's figures and animations; plots only read results, they never simulate.

`figures` builds Figs. 3-13 of Lee, Kim & Sastry (2009) and comparison figures as
`matplotlib.figure.Figure` objects on the Agg canvas (no pyplot state); `animate` writes a 3-D
GIF of a run; `style` holds the one plotting style, applied only inside `style.context()`.
"""

from quadctl.plotting.animate import animate
from quadctl.plotting.figures import (
    PAPER_FIGURES,
    compare_runs,
    ground_effect,
    inputs,
    paper_figure,
    paper_figure_build,
    paper_figure_name,
    path_3d,
    run_figures,
    save_figure,
    signal,
    slack,
    states,
)

__all__ = ["PAPER_FIGURES", "animate", "compare_runs", "ground_effect", "inputs", "paper_figure",
           "paper_figure_build", "paper_figure_name", "path_3d", "run_figures", "save_figure",
           "signal", "slack", "states"]
