"""The educational web app (``ghmpc app``): four layers (structure, location, actuators,
control), background runs with progress and cancel, results, explanations and lessons.

Modules: :mod:`~ghmpc.app.layers` (pure helpers that turn widget values into model objects and
previews), :mod:`~ghmpc.app.charts` (Plotly figures), :mod:`~ghmpc.app.jobs` (background runs),
:mod:`~ghmpc.app.explain` (soft limits and their marginal cost), :mod:`~ghmpc.app.lessons`
(the lesson pages) and ``main.py``, the Streamlit script. Nothing here runs at import time, and
only ``main.py`` imports Streamlit.
"""
