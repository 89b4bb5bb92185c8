"""Plots. The paper's figures: data in ``figure_data`` (no matplotlib), drawing in
``paper_figures``; matplotlib is only ever imported lazily, inside the drawing functions."""
