"""Views of planned paths: a meshcat page or viewer, and the paper's figures.

From Python, with the planner the result came from::

    from varplan_pin import viz

    viz.write_html(result, planner, "plan.html")  # a self-contained page
    vis = viz.show(result, planner)  # a live viewer on localhost

meshcat and matplotlib are imported only when a view is made.
"""

from varplan_pin.viz.figures import Figures, comparison_figures, paper_figures
from varplan_pin.viz.meshcat_view import draw, serve, show, static_html, write_html

__all__ = [
    "Figures",
    "comparison_figures",
    "draw",
    "paper_figures",
    "serve",
    "show",
    "static_html",
    "write_html",
]
