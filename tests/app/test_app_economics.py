"""The economics preset and the heat source in the app (issue 31, item 1): the selectors set
the widgets the preset governs (but for those the user changed), a run carries both, a loaded
scenario sets both, a reload keeps them, and layer 3 shows the sources installed."""

from __future__ import annotations

import json
import math

import pytest

from ghmpc.app import layers
from ghmpc.control.ledger import CARRIERS, PURE_CO2_PRICE
from ghmpc.control.presets import PRESETS
from ghmpc.data.gas import DEFAULT_GAS_PRICE
from ghmpc.model.actuators import size_actuators
from ghmpc.scenario import RunSettings

from ..waiting import HUNG_S, wait_for
from .conftest import MAIN

AppTest = pytest.importorskip("streamlit.testing.v1").AppTest

#: The widgets a preset sets, with each preset's value in the widget's unit.
GOVERNED = {"lettuce_price_eur_kg": ("lettuce_price", 1e3),
            "social_cost_eur_t": ("social_cost_co2", 1e6), "co2_max": ("co2_max", 1),
            "rh_max": ("rh_max", 1), "price_rh_high": ("price_rh_high", 1),
            "t_air_min": ("t_air_min", 1), "price_air_low": ("price_air_low", 1)}


def _preset_values(name: str) -> dict[str, float]:
    p = PRESETS[name]
    return {key: pytest.approx(getattr(p, attr) * f) for key, (attr, f) in GOVERNED.items()}


def _widgets(app) -> dict[str, float]:
    return {key: app.number_input(key=key).value for key in GOVERNED}


def _errors(app) -> list[str]:
    return [e.value for e in app.error]


def _actuator_table(app):
    return next(d.value for d in app.table if "chosen max" in d.value.columns)


def _caption_with(app, text: str) -> str:
    found = [c.value for c in app.caption if text in c.value]
    assert len(found) == 1, [c.value for c in app.caption]
    return found[0]


def _run_to_end(app):
    app.selectbox(key="controller").select("rule").run()
    app.number_input(key="days").set_value(0.05)
    app.number_input(key="dt").set_value(300.0).run()
    app.button(key="run_button").click().run()
    wait_for(lambda: app.session_state["job"] is None, "the run", poll_s=0.2, then=app.run)
    app.run()
    assert not app.exception and not _errors(app), _errors(app)
    return app


def test_the_default_is_the_settings_market_preset(at):
    from ghmpc.scenario.spec import flat_meta

    assert at.selectbox(key="economics").value == flat_meta("economics").default == "market"
    assert at.selectbox(key="heat_source").value == flat_meta("heat_source").default
    assert at.toggle(key="co2_dosing_stop").value is True
    assert "economics" not in at.query_params and "heat_source" not in at.query_params


def test_paper_sets_the_references_prices_limits_and_actuators(at):
    at.selectbox(key="economics").select("paper").run()
    assert not at.exception and not _errors(at), _errors(at)
    assert _widgets(at) == _preset_values("paper")
    assert at.toggle(key="co2_dosing_stop").value is False
    assert list(_actuator_table(at).index) == ["Fan", "Heater", "Humidifier", "CO2 generator",
                                               "Total"]
    assert at.query_params["economics"] in ("paper", ["paper"])


def test_market_sets_its_prices_and_limits_and_reaches_the_run(at):
    # the default: no selection needed, and none in the address
    assert _widgets(at) == _preset_values("market")
    assert at.toggle(key="co2_dosing_stop").value is True
    caption = _caption_with(at, "Economics 'market'")
    assert PRESETS["market"].lettuce_source in caption
    assert "990 EUR/t CO2e (German Environment Agency (UBA)" in caption
    # layer 3: the boiler and the bought CO2, each priced at its own carrier
    table = _actuator_table(at)
    assert list(table.index) == ["Fan", "Gas boiler", "Humidifier", "Pure CO2 supply", "Total"]
    boiler, co2 = table.loc["Gas boiler"], table.loc["Pure CO2 supply"]
    assert float(boiler["cost at 100 % [EUR/h]"].replace(",", "")) == pytest.approx(
        float(boiler["power at 100 % [kW]"].replace(",", "")) * DEFAULT_GAS_PRICE, rel=0.01)
    assert co2["power at 100 % [kW]"] == "" and co2["cost at 100 % [EUR/h]"] != ""
    assert co2["carrier"] == "pure_co2"
    assert any("Gas boiler: gas price 0.0400 EUR/kWh" in c.value
               and "Pure CO2 supply: bought at 0.10 EUR/kg" in c.value for c in at.caption)
    assert "economics" not in at.query_params
    assert any(c.value.startswith("Gas price: ") for c in at.caption)  # layer 2 names it
    _run_to_end(at)
    (label, rec), = at.session_state["runs"].items()
    assert label == "#1 rule"  # the default preset is not named
    assert rec.settings.economics.preset == "market" and rec.settings.co2_dosing_stop
    names = rec.model.input_names
    assert "boiler" in names and "pure_co2" in names and "heater" not in names
    assert rec.settings.lettuce_price == pytest.approx(PRESETS["market"].lettuce_price)
    assert rec.settings.rh_max == 87.0 and rec.settings.price_air_low == 5.0
    written = json.loads((rec.folder / "scenario.json").read_text())
    assert written["economics"] == "market" and RunSettings.from_dict(written).co2_dosing_stop
    assert json.loads((rec.folder / "kpis.json").read_text())["meta"]["economics"] == "market"


def test_market_paper_market_restores_markets_values(at):
    at.selectbox(key="economics").select("paper").run()
    at.selectbox(key="economics").select("market").run()
    assert _widgets(at) == _preset_values("market")
    assert at.toggle(key="co2_dosing_stop").value is True
    assert "Gas boiler" in _actuator_table(at).index
    assert "economics" not in at.query_params  # the default leaves the address


def test_a_value_the_user_changed_survives_a_preset_switch(at):
    at.number_input(key="lettuce_price_eur_kg").set_value(4.2)
    at.number_input(key="rh_max").set_value(80.0).run()
    at.selectbox(key="economics").select("market").run()
    assert at.number_input(key="lettuce_price_eur_kg").value == 4.2
    assert at.number_input(key="rh_max").value == 80.0
    assert at.number_input(key="co2_max").value == PRESETS["market"].co2_max  # the others move
    assert "lettuce 4.2 EUR/kg fresh (set in the scenario, lettuce_price)" in \
        _caption_with(at, "Economics 'market'")
    at.selectbox(key="economics").select("paper").run()
    assert at.number_input(key="lettuce_price_eur_kg").value == 4.2
    assert at.number_input(key="co2_max").value == PRESETS["paper"].co2_max
    s = at.session_state
    assert (s["lettuce_price_eur_kg"], s["rh_max"], s["economics"]) == (4.2, 80.0, "paper")


def test_the_heat_source_is_installed_and_the_actuator_choice_stays_with_its_slot(at):
    at.checkbox(key="act_on_heater").uncheck().run()
    at.selectbox(key="heat_source").select("heat_pump").run()
    assert not at.exception and not _errors(at), _errors(at)
    table = _actuator_table(at)
    assert list(table.index)[1] == "Heat pump" and "Pure CO2 supply" in table.index
    assert at.checkbox(key="act_on_heater").value is False
    assert table.loc["Heat pump", "chosen max"] == "0.00"
    assert at.query_params["heat_source"] in ("heat_pump", ["heat_pump"])
    at.selectbox(key="economics").select("paper").run()  # relabels "auto": the choice stays
    assert at.selectbox(key="heat_source").value == "heat_pump"
    assert list(_actuator_table(at).index)[1:4] == ["Heat pump", "Humidifier", "CO2 generator"]
    assert at.checkbox(key="act_on_heater").value is False


def test_a_scenario_file_sets_both_selectors(at):
    s = RunSettings(economics="market", heat_source="heat_pump", lettuce_price=0.003,
                    controller="rule", days=0.05, dt=300.0)
    data = json.dumps(s.to_dict()).encode()
    at.file_uploader(key="scenario_upload").set_value(("m.json", data, "application/json")).run()
    assert not at.exception and not _errors(at), _errors(at)
    assert at.selectbox(key="economics").value == "market"
    assert at.selectbox(key="heat_source").value == "heat_pump"
    assert at.toggle(key="co2_dosing_stop").value is True
    assert at.number_input(key="lettuce_price_eur_kg").value == pytest.approx(3.0)
    assert at.number_input(key="rh_max").value == PRESETS["market"].rh_max
    table = _actuator_table(at)
    assert "Heat pump" in table.index and "Pure CO2 supply" in table.index
    # the file's own lettuce price counts as chosen; its preset's limits follow the preset
    at.selectbox(key="economics").select("paper").run()
    assert at.number_input(key="lettuce_price_eur_kg").value == pytest.approx(3.0)
    assert at.number_input(key="rh_max").value == PRESETS["paper"].rh_max


def test_a_downloaded_market_scenario_loads_back(at):
    at.selectbox(key="economics").select("market").run()
    at.selectbox(key="heat_source").select("heat_pump").run()
    _run_to_end(at)
    rec = next(iter(at.session_state["runs"].values()))
    data = rec.file("scenario")
    fresh = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    fresh.run()
    fresh.file_uploader(key="scenario_upload").set_value(("s.json", data, "application/json"))
    fresh.run()
    assert not fresh.exception and not _errors(fresh), _errors(fresh)
    assert fresh.selectbox(key="economics").value == "market"
    assert fresh.selectbox(key="heat_source").value == "heat_pump"


def test_a_reload_keeps_the_preset_and_the_heat_source(at):
    at.selectbox(key="economics").select("market").run()
    at.selectbox(key="heat_source").select("electric").run()
    again = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    for key, value in at.query_params.items():  # the address the browser reloads
        again.query_params[key] = value if isinstance(value, str) else value[0]
    again.run()
    assert not again.exception, [e.value for e in again.exception]
    assert again.session_state["sid"] == at.session_state["sid"]
    assert again.selectbox(key="economics").value == "market"
    assert again.selectbox(key="heat_source").value == "electric"
    assert _widgets(again) == _preset_values("market")
    assert list(_actuator_table(again).index)[1:4] == ["Heater", "Humidifier", "Pure CO2 supply"]


def test_a_bad_preset_in_the_address_is_ignored():
    app = AppTest.from_file(str(MAIN), default_timeout=HUNG_S)
    app.query_params["economics"] = "bogus"
    app.query_params["heat_source"] = "coal"
    app.run()
    assert not app.exception and not _errors(app), _errors(app)
    assert app.selectbox(key="economics").value == "market"
    assert app.selectbox(key="heat_source").value == "auto"
    assert "economics" not in app.query_params


# ---------------------------------------------------------------------------- helpers
def test_installed_actuators_follow_the_preset_and_the_heat_source():
    names = [s.name for s in layers.installed_actuators("market", "auto")]
    assert names == ["fan", "boiler", "humidifier", "pure_co2"]
    assert [s.name for s in layers.installed_actuators("paper", "auto")] == \
        ["fan", "heater", "humidifier", "co2"]
    assert layers.installed_actuators("paper", "boiler")[1].name == "boiler"
    assert layers.installed_actuators("market", "heat_pump")[1].name == "heat_pump"


def test_the_actuator_table_prices_gas_and_bought_co2_at_their_own_carriers():
    geo = layers.build_geometry("gable", 25, 10, 4, 30, 90)
    auto = size_actuators(geo, layers.installed_actuators("market", "auto"))
    table = layers.actuator_table(auto, layers.ActuatorChoice(), 0.2, 300.0, 1e-3,
                                  {"gas_price": 0.05})
    boiler, co2, total = table.iloc[1], table.iloc[3], table.iloc[-1]
    kw = auto.boiler.max_power / 1000.0
    assert boiler["cost at 100 % [EUR/h]"] == pytest.approx(kw * 0.05)
    intensity = CARRIERS["gas"].intensity
    assert boiler["emissions at 100 % [kg CO2e/h]"] == pytest.approx(kw * intensity / 1000)
    assert math.isnan(co2["power at 100 % [kW]"])  # kg are no kW
    kg_h = auto.pure_co2.max_power / 1000.0
    assert co2["cost at 100 % [EUR/h]"] == pytest.approx(kg_h * PURE_CO2_PRICE)
    assert total["power at 100 % [kW]"] == pytest.approx(
        table.iloc[[0, 1, 2]]["power at 100 % [kW]"].sum())
    assert "" in layers.actuator_display(table).iloc[3].tolist()  # shown empty, not "nan"
