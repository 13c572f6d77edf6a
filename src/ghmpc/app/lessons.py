"""The lesson pages: short plain-language explanations shipped as Markdown files."""

from __future__ import annotations

from functools import cache
from importlib import resources

#: Lesson key -> title, in reading order.
LESSONS: dict[str, str] = {
    "greenhouse_model": "The greenhouse model",
    "crop_model": "The crop model: how lettuce grows",
    "mpc": "Model predictive control and economic MPC",
    "forecasts": "Forecasts and data",
    "sustainability": "Sustainability and the social cost of CO2",
}
#: Which lessons explain which layer of the app.
LAYER_LESSONS: dict[str, tuple[str, ...]] = {
    "structure": ("greenhouse_model",),
    "location": ("forecasts",),
    "actuators": ("greenhouse_model", "sustainability"),
    "control": ("mpc", "sustainability"),
    "results": ("crop_model", "mpc"),
}


@cache
def lesson_text(key: str) -> str:
    """The Markdown of a lesson.

    Raises
    ------
    KeyError
        For an unknown lesson key.
    """
    if key not in LESSONS:
        raise KeyError(f"no lesson {key!r}; lessons: {list(LESSONS)}")
    ref = resources.files("ghmpc.app").joinpath("lessons", f"{key}.md")
    return ref.read_text(encoding="utf-8")
