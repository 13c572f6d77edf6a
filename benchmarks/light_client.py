"""A light browser session for the load benchmark: Streamlit's WebSocket protocol, spoken as
the page's JavaScript speaks it, without a browser.

What the server does for it is what it does for a browser's page: the session is opened with a
script run (``rerun_script`` with the address's query), a click is a script run with the
button's trigger, and every ``auto_rerun`` the server asks for (the fragments that poll a
running job) is sent back as a fragment run at its interval, as the page's timers do; the
query string the server sets (``?session=``) is kept and sent with each run. Nothing is drawn:
the session keeps the text of what the server sent (``texts``) and the widgets' ids by their
labels (``buttons``).
"""

from __future__ import annotations

import asyncio
import time
from typing import Any
from urllib.parse import urlparse

from streamlit.proto.BackMsg_pb2 import BackMsg
from streamlit.proto.ForwardMsg_pb2 import ForwardMsg

#: Text fields of an element that say what the page shows.
TEXT_FIELDS = ("body", "text", "label", "value")


def _texts(element: Any) -> list[str]:
    kind = element.WhichOneof("type")
    if kind is None:
        return []
    inner = getattr(element, kind)
    out = []
    for name in TEXT_FIELDS:
        value = getattr(inner, name, None) if name in inner.DESCRIPTOR.fields_by_name else None
        if isinstance(value, str) and value:
            out.append(value)
    return out


class LightSession:
    """One session of the page over ``ws://HOST/_stcore/stream``."""

    def __init__(self, url: str, query: str = "") -> None:
        parsed = urlparse(url)
        self.ws_url = f"ws://{parsed.netloc}/_stcore/stream"
        self.query = query
        self.texts: dict[tuple[int, ...], list[str]] = {}
        self.buttons: dict[str, str] = {}
        self.widgets: dict[str, str] = {}  # every widget's id by its label
        self.timers: dict[str, float] = {}  # fragment id -> interval [s]
        self._pending_timers: dict[str, float] = {}
        self.finished = asyncio.Event()
        self.full_runs = 0
        self.fragment_runs = 0
        self._ws: Any = None
        self._tasks: list[asyncio.Task[None]] = []
        self.closed = False

    # ------------------------------------------------------------------ protocol
    async def open(self) -> None:
        import websockets

        self._ws = await websockets.connect(self.ws_url, subprotocols=["streamlit"],
                                            max_size=None, open_timeout=120)
        self._tasks.append(asyncio.create_task(self._receive()))
        await self.run()
        self._tasks.append(asyncio.create_task(self._poll()))

    async def close(self) -> None:
        self.closed = True
        for task in self._tasks:
            task.cancel()
        if self._ws is not None:
            await self._ws.close()

    async def _send(self, fragment_id: str = "", trigger: str | None = None,
                    number: tuple[str, float] | None = None) -> None:
        msg = BackMsg()
        state = msg.rerun_script
        state.query_string = self.query
        if fragment_id:
            state.fragment_id = fragment_id
            state.is_auto_rerun = True
        if trigger is not None:
            widget = state.widget_states.widgets.add()
            widget.id = trigger
            widget.trigger_value = True
        if number is not None:
            widget = state.widget_states.widgets.add()
            widget.id, widget.double_value = number
        await self._ws.send(msg.SerializeToString())

    async def run(self, trigger: str | None = None, timeout: float = 600.0) -> None:
        """A script run (with ``trigger``'s button pressed), returning when it has finished."""
        self.finished.clear()
        await self._send(trigger=trigger)
        await asyncio.wait_for(self.finished.wait(), timeout)

    async def click(self, label: str, timeout: float = 600.0) -> None:
        await self.run(trigger=self.buttons[label], timeout=timeout)

    async def set_number(self, label: str, value: float, timeout: float = 600.0) -> None:
        """A number typed into the widget ``label``; returns when the page run has finished."""
        self.finished.clear()
        await self._send(number=(self.widgets[label], value))
        await asyncio.wait_for(self.finished.wait(), timeout)

    def shows(self, text: str) -> bool:
        return any(text in t for ts in self.texts.values() for t in ts)

    async def wait_for_text(self, text: str, timeout: float = 3600.0) -> float:
        stop = time.monotonic() + timeout
        while not self.shows(text):
            if time.monotonic() > stop:
                raise TimeoutError(f"{text!r} not shown after {timeout:g} s")
            await asyncio.sleep(0.1)
        return time.time()

    async def _poll(self) -> None:
        """The page's fragment timers: a fragment run every interval the server asked for."""
        due: dict[str, float] = {}
        while not self.closed:
            now = time.monotonic()
            for fid, every in list(self.timers.items()):
                if fid not in due:
                    due[fid] = now + every
                elif now >= due[fid]:
                    due[fid] = now + every
                    await self._send(fragment_id=fid)
            for fid in [f for f in due if f not in self.timers]:
                del due[fid]
            await asyncio.sleep(0.05)

    async def _receive(self) -> None:
        async for raw in self._ws:
            if isinstance(raw, str):
                continue
            msg = ForwardMsg.FromString(raw)
            kind = msg.WhichOneof("type")
            if kind == "delta":
                path = tuple(msg.metadata.delta_path)
                delta = msg.delta
                if delta.WhichOneof("type") == "new_element":
                    element = delta.new_element
                    self.texts[path] = _texts(element)
                    kind_of = element.WhichOneof("type")
                    inner = getattr(element, kind_of) if kind_of else None
                    fields = inner.DESCRIPTOR.fields_by_name if inner is not None else {}
                    if "id" in fields and "label" in fields and inner.id:
                        self.widgets[inner.label] = inner.id
                    if kind_of == "button":
                        self.buttons[element.button.label] = element.button.id
            elif kind == "page_info_changed":
                self.query = msg.page_info_changed.query_string
            elif kind == "auto_rerun":
                self._pending_timers[msg.auto_rerun.fragment_id] = msg.auto_rerun.interval
                self.timers[msg.auto_rerun.fragment_id] = msg.auto_rerun.interval
            elif kind == "stop_auto_rerun":
                for fid in msg.stop_auto_rerun.fragment_ids:
                    self.timers.pop(fid, None)
            elif kind == "new_session":
                self._pending_timers = {}
            elif kind == "script_finished":
                status = ForwardMsg.ScriptFinishedStatus.Name(msg.script_finished)
                if status == "FINISHED_SUCCESSFULLY":  # a whole-page run: its fragments' timers
                    self.full_runs += 1
                    self.timers = dict(self._pending_timers)
                    self.finished.set()
                elif status == "FINISHED_FRAGMENT_RUN_SUCCESSFULLY":
                    self.fragment_runs += 1
