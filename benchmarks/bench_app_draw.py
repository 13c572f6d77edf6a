"""What a page interaction costs the browser: the wall time from a widget change to its answer
on the page, in one headless chromium against ``ghmpc app`` on a quiet machine (no run
queued), for the interactions ``bench_app_load.py``'s chromium probe makes and one that redraws
no figure.

Interactions, each ``--changes`` times, alternating between two values:

* ``length_flat``: layer 1's house length, the house drawn in its flat views (the default;
  the page waits for the derived floor area);
* ``length_3d``: the same with the *3-D view* toggle on (the browser redraws the WebGL scene);
* ``lettuce_price``: layer 4's lettuce price (the page waits for the caption that quotes it).

Without a graphics card chromium draws WebGL in software (SwiftShader): the difference between
the first two is what the 3-D view costs a student's browser drawn that way. The browser runs
at nice :data:`NICE`, as the load test's probe.

Run: PYTHONPATH=src .venv/bin/python benchmarks/bench_app_draw.py [--changes 12]
Writes benchmarks/results/app_draw.json.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from machine import machine_info  # benchmarks/ is the script's folder

from ghmpc.app.server import CHROMIUM, CHROMIUM_ARGS, serve_app

OUT = Path(__file__).parent / "results" / "app_draw.json"
#: The browser's nice value (bench_app_load.PROBE_NICE: below the server, above the runs).
NICE = 5
#: Seconds to let the page settle after it opened and between two changes.
SETTLE_S = 2.0
#: label, the two values, the text that shows the answer, whether that text is matched whole
INTERACTIONS: dict[str, tuple[str, tuple[float, float], Callable[[float], str], bool]] = {
    "length_flat": ("Length [m]", (26.0, 25.0), lambda v: f"{v * 10:.2f}", True),
    "length_3d": ("Length [m]", (26.0, 25.0), lambda v: f"{v * 10:.2f}", True),
    "lettuce_price": ("Lettuce price [EUR/kg fresh]", (1.9, 2.0),
                      lambda v: f"lettuce {v:g} EUR/kg fresh", False),
}


def summary(times: list[float]) -> dict[str, Any]:
    """Median and p95 of the changes after the first (the first pays the page's warm-up),
    and every time."""
    rest = sorted(times[1:])
    p95 = rest[min(len(rest) - 1, round(0.95 * (len(rest) - 1)))] if rest else None
    return {"median_s": statistics.median(rest) if rest else None, "p95_s": p95,
            "first_s": times[0] if times else None, "times_s": [round(t, 3) for t in times]}


async def measure(url: str, changes: int) -> dict[str, Any]:
    from playwright.async_api import async_playwright

    out: dict[str, Any] = {}
    async with async_playwright() as pw:
        browser = await pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                           args=CHROMIUM_ARGS)
        context = await browser.new_context(viewport={"width": 1400, "height": 1600})
        page = await context.new_page()
        await page.goto(url)
        await page.get_by_role("tab", name="1 · Structure").wait_for(timeout=120_000)
        _renice_browser()  # its renderer exists once the page is open
        await asyncio.sleep(SETTLE_S)
        for name, (label, values, answer, exact) in INTERACTIONS.items():
            if name == "length_3d":
                await page.get_by_text("3-D view", exact=True).click()
                # the flat views' title gone: the 3-D scene is drawn in their place
                await page.get_by_text("plan, from above").wait_for(state="detached",
                                                                      timeout=120_000)
            if name == "lettuce_price":
                await page.get_by_role("tab", name="4 · Control & run").click()
            await asyncio.sleep(SETTLE_S)
            times = []
            for i in range(changes):
                value = values[i % 2]
                box = page.get_by_label(label, exact=True)
                t0 = time.perf_counter()
                await box.fill(f"{value:g}")
                await box.press("Enter")
                await page.get_by_text(answer(value), exact=exact).first.wait_for(
                    timeout=120_000)
                times.append(time.perf_counter() - t0)
                await asyncio.sleep(SETTLE_S)
            out[name] = summary(times)
            print(f"{name:14s} median {out[name]['median_s']:.2f} s  p95 {out[name]['p95_s']:.2f} s"
                  f"  first {out[name]['first_s']:.2f} s", flush=True)
        await browser.close()
    return out


def _renice_browser() -> None:
    """The chromium processes this script started (its children's children) at :data:`NICE`."""
    import psutil

    for proc in psutil.Process().children(recursive=True):
        if "chrom" in proc.name().lower():
            try:
                proc.nice(NICE)
            except psutil.Error:  # gone meanwhile
                pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--changes", type=int, default=12, help="changes per interaction")
    args = ap.parse_args()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as home:
        env = {**os.environ, "GHMPC_APP_DIR": home, "GHMPC_APP_WORKERS": "1", "HOME": home}
        with serve_app(env, home) as app:
            result = asyncio.run(measure(app.url, args.changes))
    OUT.write_text(json.dumps({"interactions": result, "changes": args.changes,
                               "browser_nice": NICE, "load_before": list(load_before),
                               "load_after": list(os.getloadavg()), "machine": machine_info()},
                              indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
