"""HTTP plumbing: cache, stale-if-error, retries, error mapping, corrupted cache, secrets."""

from __future__ import annotations

import logging
import time
from datetime import timedelta

import pytest
import requests
import responses
from responses import matchers

from ghmpc.data import http
from ghmpc.data.http import get_json, make_session
from ghmpc.errors import DataSourceError

URL = "https://api.example.org/v1/thing"


def test_get_json_live_then_cache(session, mocked):
    mocked.get(URL, json={"a": 1}, match=[matchers.query_param_matcher({"q": "x"})])
    assert get_json(session, URL, {"q": "x"}, source_name="Example") == ({"a": 1}, False)
    assert get_json(session, URL, {"q": "x"}, source_name="Example") == ({"a": 1}, True)
    assert len(mocked.calls) == 1


def test_stale_cache_served_when_offline(cache_file, mocked):
    # the answer expires at once; the second request fails, and the stale answer is served
    s = make_session(
        cache_file, expire_after=timedelta(milliseconds=1), urls_expire_after={}, backoff_factor=0
    )
    mocked.get(URL, json={"a": 1})
    assert get_json(s, URL, None, source_name="Example") == ({"a": 1}, False)
    time.sleep(0.01)
    mocked.replace(responses.GET, URL, body=requests.exceptions.ConnectionError("network down"))
    assert get_json(s, URL, None, source_name="Example") == ({"a": 1}, True)
    assert len(mocked.calls) == 2  # it did try the network
    s.close()


def test_stale_cache_survives_a_new_session(cache_file, mocked):
    s1 = make_session(
        cache_file, expire_after=timedelta(milliseconds=1), urls_expire_after={}, backoff_factor=0
    )
    mocked.get(URL, json={"b": 2})
    get_json(s1, URL, None, source_name="Example")
    s1.close()
    time.sleep(0.01)
    mocked.replace(responses.GET, URL, body=requests.exceptions.ConnectionError("network down"))
    s2 = make_session(cache_file, backoff_factor=0)
    assert get_json(s2, URL, None, source_name="Example") == ({"b": 2}, True)
    s2.close()


def test_4xx_names_source_status_and_api_message(session, mocked):
    mocked.get(URL, status=400, json={"error": True, "reason": "Cannot parse 'latitude'"})
    with pytest.raises(
        DataSourceError, match=r"Example answered HTTP 400.*Cannot parse 'latitude'"
    ):
        get_json(session, URL, None, source_name="Example")


def test_nested_error_message(session, mocked):
    mocked.get(URL, status=400, json={"error": {"code": "400 Bad Request", "message": "bad date"}})
    with pytest.raises(DataSourceError, match=r"bad date \(400 Bad Request\)"):
        get_json(session, URL, None, source_name="Example")


def test_429_is_retried_then_succeeds(session, mocked):
    mocked.get(URL, status=429, headers={"Retry-After": "0"}, json={"reason": "slow down"})
    mocked.get(URL, json={"ok": True})
    payload, _ = get_json(session, URL, None, source_name="Example")
    assert payload == {"ok": True}
    assert len(mocked.calls) == 2


def test_5xx_exhausts_retries(cache_file, mocked):
    s = make_session(cache_file, retries=2, backoff_factor=0)
    mocked.get(URL, status=503, body="Service Unavailable")
    with pytest.raises(DataSourceError, match=r"HTTP 503.*Service Unavailable"):
        get_json(s, URL, None, source_name="Example")
    assert len(mocked.calls) == 3  # first try + 2 retries
    s.close()


def test_error_answers_are_not_cached(session, mocked):
    mocked.get(URL, status=500, json={"reason": "boom"})
    with pytest.raises(DataSourceError):
        get_json(session, URL, None, source_name="Example")
    mocked.replace(responses.GET, URL, json={"ok": 1})
    assert get_json(session, URL, None, source_name="Example") == ({"ok": 1}, False)


def test_retry_after_is_capped():
    retry = http.make_retry()
    response = type("R", (), {"headers": {"Retry-After": "86400"}})()
    assert retry.get_retry_after(response) == http.MAX_RETRY_AFTER_S
    assert retry.respect_retry_after_header
    assert set(http.RETRY_STATUSES) == {429, 500, 502, 503, 504}


@pytest.mark.parametrize(
    ("exc", "pattern"),
    [
        (requests.exceptions.ReadTimeout("read timed out"), "no answer within the timeout"),
        (requests.exceptions.ConnectTimeout("connect timed out"), "no answer within the timeout"),
        (requests.exceptions.ConnectionError("refused"), "cannot connect to api.example.org"),
    ],
)
def test_network_failures(session, mocked, exc, pattern):
    mocked.get(URL, body=exc)
    with pytest.raises(DataSourceError, match=pattern) as info:
        get_json(session, URL, None, source_name="Example")
    assert info.value.__cause__ is exc


def test_malformed_json(session, mocked):
    mocked.get(URL, body="<html>maintenance</html>", content_type="text/html")
    with pytest.raises(DataSourceError, match="not valid JSON"):
        get_json(session, URL, None, source_name="Example")


def test_corrupted_cache_is_moved_aside(cache_file, mocked, caplog):
    cache_file.write_bytes(b"this is not a database" * 100)
    with caplog.at_level(logging.WARNING, logger="ghmpc.data.http"):
        s = make_session(cache_file, backoff_factor=0)
    assert "unreadable" in caplog.text
    aside = list(cache_file.parent.glob("http_cache.sqlite.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_bytes().startswith(b"this is not")
    mocked.get(URL, json={"a": 1})
    assert get_json(s, URL, None, source_name="Example") == ({"a": 1}, False)
    assert get_json(s, URL, None, source_name="Example") == ({"a": 1}, True)
    s.close()


def test_default_cache_path_from_env(monkeypatch, tmp_path):
    monkeypatch.setenv("GHMPC_CACHE_DIR", str(tmp_path / "here"))
    assert http.default_cache_path() == tmp_path / "here" / "http_cache.sqlite"
    monkeypatch.delenv("GHMPC_CACHE_DIR")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert http.default_cache_path() == tmp_path / "home" / ".cache" / "ghmpc" / "http_cache.sqlite"
    s = make_session()
    assert (tmp_path / "home" / ".cache" / "ghmpc" / "http_cache.sqlite").is_file()
    s.close()


def test_session_settings(session):
    assert session.settings.stale_if_error is True
    assert "auth-token" in session.settings.ignored_parameters
    assert "securityToken" in session.settings.ignored_parameters
    retry = session.get_adapter("https://x.org").max_retries
    assert retry.total == 3 and 429 in retry.status_forcelist


def test_token_header_never_logged_nor_cached(session, mocked, caplog, cache_file, fake_token):
    mocked.get(URL, json={"a": 1}, match=[matchers.header_matcher({"auth-token": fake_token})])
    with caplog.at_level(logging.DEBUG):
        get_json(
            session, URL, {"zone": "SK"}, source_name="Example", headers={"auth-token": fake_token}
        )
        get_json(
            session, URL, {"zone": "SK"}, source_name="Example", headers={"auth-token": fake_token}
        )
    assert fake_token not in caplog.text
    assert fake_token.encode() not in cache_file.read_bytes()
    assert len(mocked.calls) == 1


def test_token_redacted_from_error_message(session, mocked, fake_token):
    mocked.get(URL, status=403, json={"message": f"token {fake_token} is not valid"})
    with pytest.raises(DataSourceError) as info:
        get_json(session, URL, None, source_name="Example", headers={"auth-token": fake_token})
    assert fake_token not in str(info.value)
    assert "check the API token" in str(info.value)


def test_redact_and_filter(monkeypatch, caplog, fake_token):
    monkeypatch.setenv("ENTSOE_TOKEN", fake_token)
    assert (
        http.redact(f"https://h/api?securityToken={fake_token}&x=1")
        == "https://h/api?securityToken=***&x=1"
    )
    assert fake_token not in http.redact(f"params {{'securityToken': '{fake_token}'}}")
    assert fake_token not in http.redact(f"plain {fake_token}")
    logger = logging.getLogger("ghmpc.tests.third_party")
    http.install_redacting_filter("ghmpc.tests.third_party")
    with caplog.at_level(logging.DEBUG, logger="ghmpc.tests.third_party"):
        logger.debug("GET /api?securityToken=%s", fake_token)
        try:
            raise RuntimeError(f"failed for url /api?securityToken={fake_token}")
        except RuntimeError:
            logger.warning("request failed", exc_info=True)
    assert "securityToken=***" in caplog.text
    assert fake_token not in caplog.text
