"""End to end in a real browser: Debian's chromium driven by Playwright against ``ghmpc app``.

One server and one browser for the module; each test opens its own page, i.e. its own browser
session. Only 127.0.0.1 is reachable (pytest-socket ``allow_hosts``; an ``enable_socket``
marker would lift every restriction, so it is not used). Screenshots go to
``tests/app/artifacts/``.

* a run finished with the Results tab open is drawn there once its folder is complete on
  disk, without a reload (issue 34, item 2);
* a 30 x 12 m house and a short economic MPC (0.1 day at 300 s, horizon 6): the phases before
  the first step, the KPI table, the four downloads one after the other (each parsed), a
  reload that lists the run again, and deleting it;
* the place typed in layer 2 survives switching "Where" away and back, and is the place of the
  run and of its downloaded scenario, which loads back into the page (and a bad file does not);
* upload errors name the user's file, an unknown place is one message, and Cancel shows at
  once on the whole page;
* hostile input (issue 34, item 5): Markdown and 10,000 characters in ``?session=``, scenario
  files nested 10,000 deep, with a 5000-digit number or naming ``/etc``, a weather CSV dated
  9999: each a plain message, no link or image, no traceback, no server folder.
"""

from __future__ import annotations

import io
import json
import re
from urllib.parse import parse_qs, urlparse

import pandas as pd
import pytest

from ghmpc.app.server import CHROMIUM, CHROMIUM_ARGS

from ..waiting import HUNG_MS, wait_for
from .conftest import ARTIFACTS

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.allow_hosts(["127.0.0.1"]),
    pytest.mark.skipif(not CHROMIUM.exists(),
                       reason="/usr/bin/chromium is missing: apt-get install chromium "
                              "(.ci/run installs it); Playwright's own browsers are not used"),
]

RUN_TIMEOUT_MS = HUNG_MS  # a safety stop for a hang (tests/waiting.py), not a budget
#: Counts the page's script runs: Streamlit marks its root ``data-test-script-state="running"``
#: for each one (its own end-to-end tests wait on the same attribute).
COUNT_RUNS_JS = """
new MutationObserver(() => {
  const app = document.querySelector("[data-testid='stApp']");
  const state = app && app.getAttribute('data-test-script-state');
  if (state === 'running' && window.__ghmpcLast !== 'running') {
    window.__ghmpcRuns = (window.__ghmpcRuns || 0) + 1;
  }
  window.__ghmpcLast = state;
}).observe(document, {attributes: true, subtree: true, childList: true,
                      attributeFilter: ['data-test-script-state']});
"""
#: The phases a run shows before its first step is done (layers.PHASE_TEXT).
EARLY_PHASE = re.compile(r"starting|loading the weather|spinning up|building the controller|"
                         r"compiling the controller|first step")


@pytest.fixture(scope="module")
def sync_api():
    api = pytest.importorskip("playwright.sync_api")
    # every assertion waits as long as a hang allows, not the default 5 s that a page run on
    # a loaded machine exceeds
    api.expect.set_options(timeout=HUNG_MS)
    return api


@pytest.fixture(scope="module")
def browser(sync_api):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser, app_server):
    context = browser.new_context(viewport={"width": 1400, "height": 2400}, accept_downloads=True)
    # every action waits for its element as long as a hang allows, never a budget of the
    # default 30 s that a loaded machine's page runs exceed
    context.set_default_timeout(HUNG_MS)
    context.add_init_script(COUNT_RUNS_JS)
    pg = context.new_page()
    pg.goto(app_server)
    pg.get_by_role("tab", name="1 · Structure").wait_for(timeout=HUNG_MS)
    try:
        yield pg
    finally:
        context.close()


def _runs(page) -> int:
    """How many script runs the page has started (:data:`COUNT_RUNS_JS`)."""
    return int(page.evaluate("() => window.__ghmpcRuns || 0"))


def _settled(page, runs_before: int) -> None:
    """Wait for a script run started after ``runs_before`` runs to end: the page's answer to
    a change, not a fixed pause that a loaded machine outlasts."""
    page.wait_for_function(
        "n => (window.__ghmpcRuns || 0) > n && document.querySelector("
        "\"[data-testid='stApp']\")?.getAttribute('data-test-script-state') === 'notRunning'",
        arg=runs_before, timeout=HUNG_MS)


def _number(page, label: str, value: float) -> None:
    """Type ``value`` into a number box and wait for the page's run that takes it; typed
    again if that run showed the box's old value (a change typed while the page still ran
    for the previous one can be overwritten by it)."""
    box = page.get_by_label(label, exact=True)
    for _ in range(5):
        if float(box.input_value()) == float(value):
            return
        before = _runs(page)
        box.fill(str(value))
        box.press("Enter")
        _settled(page, before)
    assert float(box.input_value()) == float(value), f"{label!r} does not keep {value}"


def _text(page, label: str, value: str) -> None:
    box = page.get_by_label(label, exact=True)
    for _ in range(5):
        if box.input_value() == value:
            return
        before = _runs(page)
        box.fill(value)
        box.press("Enter")
        _settled(page, before)
    assert box.input_value() == value, f"{label!r} does not keep {value!r}"


def _where(page, mode: str) -> None:
    choice = page.get_by_role("radiogroup").get_by_role("radio", name=mode, exact=True)
    if choice.is_checked():
        return
    before = _runs(page)
    page.get_by_role("radiogroup").get_by_text(mode, exact=True).click()
    _settled(page, before)


def _select(page, label: str, option: str) -> None:
    before = _runs(page)
    page.get_by_label(label, exact=False).first.click()
    page.get_by_role("option", name=option).click()
    _settled(page, before)


def _download(page, button: str) -> tuple[str, bytes]:
    with page.expect_download(timeout=HUNG_MS) as info:
        page.get_by_role("button", name=button).click()
    path = info.value.path()
    return info.value.suggested_filename, open(path, "rb").read()


def _short_run(page, sync_api, controller: str = "rule") -> None:
    page.get_by_role("tab", name="4 · Control & run").click()
    _select(page, "Controller", controller)
    _number(page, "Run length [days] (at most 15)", 0.05)
    _number(page, "Sampling time [s]", 300)
    page.get_by_role("button", name="▶ Run").click()
    sync_api.expect(page.get_by_text("finished in", exact=False)).to_be_visible(
        timeout=RUN_TIMEOUT_MS)


def test_a_finished_run_is_drawn_without_a_reload(page, sync_api, served_app):
    """The page polls its running job (a fragment) and, when the job ends, runs once with its
    results: waited for is the run's folder complete on disk, then its results on the open
    Results tab of the same page."""
    expect = sync_api.expect
    _, data = served_app
    page.get_by_role("tab", name="4 · Control & run").click()
    _select(page, "Controller", "rule")
    _number(page, "Run length [days] (at most 15)", 0.05)
    _number(page, "Sampling time [s]", 300)
    page.get_by_role("button", name="▶ Run").click()
    page.get_by_role("tab", name="Results").click()
    panel = page.get_by_role("tabpanel", name="Results")
    runs = data / "sessions" / parse_qs(urlparse(page.url).query)["session"][0] / "runs"
    wait_for(lambda: any(runs.glob("*/app_run.json")), "the run's folder on disk", poll_s=0.1)
    expect(panel.get_by_role("heading", name=re.compile(r"#\d+ rule"))).to_be_visible(
        timeout=HUNG_MS)
    expect(panel.locator("[data-testid='stTable']").filter(
        has_text="Net (total + limit cost)").first).to_be_visible(timeout=HUNG_MS)
    expect(panel.locator("[data-testid='stPlotlyChart'] .main-svg").first).to_be_visible(
        timeout=HUNG_MS)


def test_greenhouse_to_kpis_downloads_and_reload(page, sync_api):
    expect = sync_api.expect
    # layer 1: a 30 x 12 m greenhouse; the derived floor area follows
    _number(page, "Length [m]", 30)
    _number(page, "Width [m]", 12)
    expect(page.get_by_text("360.00", exact=True)).to_be_visible(timeout=HUNG_MS)
    expect(page.locator("[data-testid='stPlotlyChart']").first).to_be_visible()
    assert re.search(r"[?&]session=[0-9a-f]{32}", page.url), page.url
    # layer 3: the actuator table fits the page and its Total row has no "None" (item 17)
    page.get_by_role("tab", name="3 · Actuators").click()
    table = page.locator("[data-testid='stTable']").filter(has_text="Total").first
    expect(table).to_be_visible()
    expect(table).not_to_contain_text("None")
    assert table.evaluate("el => el.scrollWidth <= el.clientWidth + 1")
    # layer 4: a short economic MPC; before its first step it shows what it is doing
    page.get_by_role("tab", name="4 · Control & run").click()
    _number(page, "Run length [days] (at most 15)", 0.1)
    _number(page, "Sampling time [s]", 300)
    _number(page, "Horizon [steps]", 6)
    expect(page.get_by_text("29 steps of 300 s", exact=False)).to_be_visible()
    page.get_by_role("button", name="▶ Run").click()
    # the first run of a fresh server waits in the queue until the pool's workers are up
    # (over 30 s in a CI run of the whole suite; the page says "queued" meanwhile)
    expect(page.get_by_text(EARLY_PHASE).first).to_be_visible(timeout=RUN_TIMEOUT_MS)
    expect(page.get_by_text("finished in", exact=False)).to_be_visible(timeout=RUN_TIMEOUT_MS)
    # results: the paper's KPI table
    page.get_by_role("tab", name="Results").click()
    expect(page.get_by_role("heading", name="#1 nempc")).to_be_visible(timeout=HUNG_MS)
    kpi = page.locator("[data-testid='stTable']").filter(has_text="Crop value at end")
    expect(kpi.first).to_be_visible()
    expect(kpi.first).to_contain_text("Energy (Solver)")
    expect(kpi.first).to_contain_text("Total")
    page.screenshot(path=str(ARTIFACTS / "e2e_results.png"))
    # downloads one right after the other (item 16): every file arrives and parses
    page.get_by_role("tab", name="Downloads").click()
    name, data = _download(page, "Trajectory CSV")
    frame = pd.read_csv(io.BytesIO(data))
    assert name == "1_nempc_trajectory.csv" and len(frame) == 30
    for col in ("time", "t_air", "co2_ppm", "rh", "x_sdw", "x_nsdw", "u_heater",
                "solver_status"):
        assert col in frame.columns
    assert frame["solver_status"].dropna().size == 29
    name, data = _download(page, "Trajectory Parquet")
    pq = pd.read_parquet(io.BytesIO(data))
    assert name.endswith(".parquet") and len(pq) == 30
    assert json.loads(_download(page, "KPI JSON")[1])["total"] != 0
    assert json.loads(_download(page, "Scenario JSON")[1])["horizon"] == 6
    _, again = _download(page, "Trajectory Parquet")  # the same button twice
    assert len(pd.read_parquet(io.BytesIO(again))) == 30
    # a reload keeps the run (item 11): same address, new Streamlit session, run read from disk
    url = page.url
    page.reload()
    assert page.url == url
    expect(page.get_by_text("read back from disk", exact=False)).to_be_visible(timeout=HUNG_MS)
    page.get_by_role("tab", name="Results").click()
    expect(page.get_by_role("heading", name="#1 nempc")).to_be_visible(timeout=HUNG_MS)
    page.get_by_role("button", name="🗑 Delete this run").click()
    expect(page.get_by_text("No runs yet", exact=False)).to_be_visible(timeout=HUNG_MS)
    page.reload()
    page.get_by_role("tab", name="Results").click()
    expect(page.get_by_text("No runs yet", exact=False)).to_be_visible(timeout=HUNG_MS)


def test_place_survives_mode_switches_and_scenario_round_trip(page, sync_api):
    expect = sync_api.expect
    page.get_by_role("tab", name="2 · Location").click()
    _where(page, "Place")
    _text(page, "Place name (e.g. 'Bratislava' or 'Valencia, ES')", "Vienna")
    expect(page.get_by_text("Vienna (AT)", exact=False)).to_be_visible(timeout=HUNG_MS)
    _where(page, "Coordinates")
    _where(page, "Offline default site")
    page.get_by_role("tab", name="1 · Structure").click()  # and another tab
    page.get_by_role("tab", name="2 · Location").click()
    _where(page, "Place")
    box = page.get_by_label("Place name (e.g. 'Bratislava' or 'Valencia, ES')", exact=True)
    expect(box).to_have_value("Vienna")  # item 10: not back to Bratislava
    _short_run(page, sync_api)
    page.get_by_role("tab", name="Results").click()
    page.get_by_role("tab", name="Downloads").click()
    name, data = _download(page, "Scenario JSON")
    scenario = json.loads(data)
    assert scenario["place"] == "Vienna" and scenario["controller"] == "rule"
    # change the page, then load the downloaded file back (item 12)
    page.get_by_role("tab", name="2 · Location").click()
    _text(page, "Place name (e.g. 'Bratislava' or 'Valencia, ES')", "Graz")
    page.get_by_role("tab", name="1 · Structure").click()
    _number(page, "Length [m]", 40)
    uploader = page.get_by_role("region", name="Load a scenario (a downloaded scenario.json)"
                                ).locator("input[type='file']")
    uploader.set_input_files(files=[{"name": name, "mimeType": "application/json",
                                     "buffer": data}])
    expect(page.get_by_text(f"Loaded '{name}'", exact=False)).to_be_visible(timeout=HUNG_MS)
    expect(page.get_by_label("Length [m]", exact=True)).to_have_value("25.00")
    page.get_by_role("tab", name="2 · Location").click()
    expect(box).to_have_value("Vienna")
    page.get_by_role("tab", name="4 · Control & run").click()
    expect(page.get_by_label("Run length [days] (at most 15)", exact=True)).to_have_value("0.050", timeout=HUNG_MS)
    page.get_by_role("button", name="▶ Run").click()
    expect(page.get_by_text("'#2 rule' finished in", exact=False)).to_be_visible(
        timeout=RUN_TIMEOUT_MS)
    # a bad file is a message, and changes nothing
    uploader.set_input_files(files=[{"name": "bad.json", "mimeType": "application/json",
                                     "buffer": b'{"days": 40}'}])
    expect(page.get_by_text("Scenario not loaded: 'bad.json'", exact=False)).to_be_visible(
        timeout=HUNG_MS)
    expect(page.get_by_label("Run length [days] (at most 15)", exact=True)).to_have_value("0.050", timeout=HUNG_MS)


def test_clear_errors_and_immediate_cancel(page, sync_api):
    expect = sync_api.expect
    page.get_by_role("tab", name="2 · Location").click()
    # item 13: the user's file name, not the server's temporary file
    _where(page, "Weather file")
    uploader = page.get_by_role("region", name="Weather CSV (at most 20 MB)").locator(
        "input[type='file']")
    uploader.set_input_files(files=[{"name": "my_site_2023.csv", "mimeType": "text/csv",
                                     "buffer": b"time,temp_air\n2024-01-01T00:00Z,5\n"}])
    alert = page.locator("[data-testid='stAlert']").filter(has_text="Weather file rejected")
    expect(alert).to_contain_text("'my_site_2023.csv'", timeout=HUNG_MS)
    expect(alert).not_to_contain_text("/tmp")
    expect(alert).not_to_contain_text("weather.csv")
    # an unknown place: one message, with the suggestions from the city list once
    _where(page, "Place")
    _text(page, "Place name (e.g. 'Bratislava' or 'Valencia, ES')", "Atlantiss")
    errors = page.locator("[data-testid='stAlert']").filter(has_text="Atlantiss")
    expect(errors).to_have_count(1, timeout=HUNG_MS)
    assert page.get_by_text(re.compile("did you mean")).count() == 1
    # item 14: the phase before the first step, and Cancel says so at once everywhere
    _where(page, "Offline default site")
    page.get_by_role("tab", name="4 · Control & run").click()
    page.get_by_role("button", name="▶ Run").click()  # the default 1-day NMPC
    expect(page.get_by_text(EARLY_PHASE).first).to_be_visible(timeout=HUNG_MS)
    page.get_by_role("button", name="✖ Cancel").click()
    # the next page run says so (no step needs to finish first): that the run is being
    # cancelled or, as a cancel before the first step stops the run within a page run, that
    # it was; a page run slowed by the run's thread only makes it later
    said = page.get_by_text(re.compile(r"Cancelling '#1 nempc'|'#1 nempc' cancelled by the user"))
    expect(said.first).to_be_visible(timeout=HUNG_MS)
    page.screenshot(path=str(ARTIFACTS / "e2e_cancelling.png"))
    expect(page.get_by_text("cancelled by the user", exact=False).first).to_be_visible(
        timeout=RUN_TIMEOUT_MS)
    expect(page.get_by_text("is running", exact=False)).to_have_count(0)


def test_hostile_address_and_files_are_plain_messages(page, sync_api, app_server):
    """Issue 34, item 5, on the served page: Markdown in the address is shown as typed (no
    link, no image fetched), hostile files are one message each, never a traceback."""
    from urllib.parse import quote

    expect = sync_api.expect
    evil = "[click here](https://evil.example) ![x](https://evil.example/i.png)"
    page.goto(f"{app_server}/?session={quote(evil + 'x' * 10_000)}")
    note = page.locator("[data-testid='stAlert']").filter(has_text="The address names the session")
    # as typed (an invisible word joiner breaks the address), cut to its first 40 characters
    from ghmpc.app.text import JOINER
    expect(note).to_contain_text(evil[:40].replace("://", JOINER + "://") + "…",
                                 timeout=HUNG_MS)
    expect(note).to_contain_text(f"({len(evil) + 10_000:,} characters)")
    assert page.locator("a[href*='evil.example'], img[src*='evil.example']").count() == 0
    uploader = page.get_by_role("region", name="Load a scenario (a downloaded scenario.json)"
                                ).locator("input[type='file']")
    for name, data, says in (
            ("deep.json", b"[" * 10_000 + b"]" * 10_000, "nests its brackets too deep"),
            ("big.json", b'{"days": ' + b"9" * 5000 + b"}", "JSON numbers cannot carry"),
            ("etc.json", b'{"weather_file": "/etc", "latitude": 52, "longitude": 4}',
             "is not one uploaded in this session")):
        uploader.set_input_files(files=[{"name": name, "mimeType": "application/json",
                                         "buffer": data}])
        expect(page.get_by_text(says, exact=False)).to_be_visible(timeout=HUNG_MS)
    page.get_by_role("tab", name="2 · Location").click()
    weather = page.get_by_role("region", name="Weather CSV (at most 20 MB)").locator(
        "input[type='file']")
    weather.set_input_files(files=[{"name": "future.csv", "mimeType": "text/csv", "buffer": (
        b"time,temp_air,relative_humidity,wind_speed,ghi,dni,dhi\n"
        b"9999-01-01T00:00Z,5,80,2,0,0,0\n9999-01-01T01:00Z,5,80,2,0,0,0\n")}])
    alert = page.locator("[data-testid='stAlert']").filter(has_text="Weather file rejected")
    expect(alert).to_contain_text("column 'time' runs from 9999-01-01", timeout=HUNG_MS)
    body = page.locator("body")
    for never in ("Traceback", "Unexpected error", "is a folder", "/app-data/"):
        expect(body).not_to_contain_text(never)
    assert page.locator("[data-testid='stException']").count() == 0
