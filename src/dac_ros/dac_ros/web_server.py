"""The browser teleop's HTTP and websocket server (aiohttp), on an asyncio loop in a thread of its own.

No ROS here: ``web_teleop`` hands the server what the pages are sent (the status, the
latest camera frame, replies), from any thread, and gets each page's messages back
through ``on_message(now, page, text)`` and ``on_page(now, page, opened)``, called on the
server's thread with ``time.monotonic()`` arrival times.

Routes: ``/`` the page, ``/static/...`` its script and style (``dac_ros/web``), ``/ws`` the
websocket. With a token set, every request must carry it (``?token=``, the cookie the
page gets with ``/``, or ``Authorization: Bearer``); a websocket whose ``Origin`` is not
the page's own is refused. Each page is sent only the newest status and frame: a slow
page skips frames instead of falling behind.
"""
from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from aiohttp import WSMsgType, web

from dac_ros.web_teleop import TOKEN_COOKIE, TOKEN_QUERY, authorised, bearer, same_origin, status_json

WEB_DIR = Path(__file__).resolve().parent / "web"
START_TIMEOUT_S = 10.0


@dataclass
class _Page:
    """One connected page: what is waiting to be sent to it (newest only, per kind)."""

    ws: web.WebSocketResponse
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    status: str | None = None      # the newest status made for it
    status_due: bool = False       # ... and not sent yet
    frame: bytes | None = None     # the newest frame not sent yet
    notes: list[str] = field(default_factory=list)   # one-off messages (hello, rejections), in order


def display_url(host: str, port: int, token: bool) -> str:
    """The address to open (the token itself is not printed: it would end up in logs)."""
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/" + (f"?{TOKEN_QUERY}=<web.token>" if token else "")


class WebServer:
    """Serves the page on ``host``:``port`` (0: any free port) until :meth:`close`."""

    def __init__(self, host: str, port: int, token: str, hello: dict[str, Any],
                 on_message: Callable[[float, int, Any], None], on_page: Callable[[float, int, bool], None],
                 web_dir: Path = WEB_DIR):
        self.host, self.port, self.token, self.web_dir = host, port, token, web_dir
        self.hello = json.dumps({"type": "hello", "config": hello})
        self.on_message, self.on_page = on_message, on_page
        self.pages: dict[int, _Page] = {}        # the loop's; len() is safe to read from any thread
        self._ids = 0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True, name="web_server")
        self._runner: web.AppRunner | None = None

    # ------------------------------------------------------------------ life cycle

    def start(self) -> int:
        """Bind and serve; returns the port. Raises ValueError if the address cannot be served."""
        self._thread.start()
        future = asyncio.run_coroutine_threadsafe(self._start(), self._loop)
        try:
            self.port = future.result(START_TIMEOUT_S)
        except OSError as error:
            self.close()
            raise ValueError(f"cannot serve on {self.host}:{self.port} (web.host, web.port): "
                             f"{error.strerror or error}") from None
        return self.port

    async def _start(self) -> int:
        app = web.Application(middlewares=[self._auth])
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._websocket)
        app.router.add_static("/static/", self.web_dir)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await self._runner.setup()
        family = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_STREAM)[0][0]
        sock = socket.socket(family, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((self.host, self.port))
        except OSError:
            sock.close()
            raise
        await web.SockSite(self._runner, sock).start()
        return sock.getsockname()[1]

    def close(self) -> None:
        """Close every page and stop serving (from any thread but the server's; any number of times)."""
        if not self._thread.is_alive():
            return
        if self._runner is not None:
            try:
                asyncio.run_coroutine_threadsafe(self._stop(), self._loop).result(START_TIMEOUT_S)
            except (TimeoutError, RuntimeError):
                pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(START_TIMEOUT_S)

    async def _stop(self) -> None:
        for page in list(self.pages.values()):
            await page.ws.close()
        await self._runner.cleanup()

    # ------------------------------------------------------------------ to the pages (any thread)

    def send_status(self, make: Callable[[int], dict[str, Any]]) -> None:
        """Send every page the status ``make(page)`` (called on the server's thread)."""
        self._loop.call_soon_threadsafe(self._set_status, make)

    def send_frame(self, jpeg: bytes) -> None:
        self._loop.call_soon_threadsafe(self._set_frame, jpeg)

    def send_note(self, page: int, message: dict[str, Any]) -> None:
        self._loop.call_soon_threadsafe(self._add_note, page, json.dumps(message))

    def _set_status(self, make) -> None:
        for page_id, page in self.pages.items():
            text = status_json(make(page_id))
            if text != page.status:
                page.status, page.status_due = text, True
                page.wake.set()

    def _set_frame(self, jpeg: bytes) -> None:
        for page in self.pages.values():
            page.frame = jpeg
            page.wake.set()

    def _add_note(self, page_id: int, text: str) -> None:
        page = self.pages.get(page_id)
        if page is not None:
            page.notes.append(text)
            page.wake.set()

    # ------------------------------------------------------------------ handlers

    @web.middleware
    async def _auth(self, request: web.Request, handler):
        if not authorised(self.token, request.query.get(TOKEN_QUERY), request.cookies.get(TOKEN_COOKIE),
                          bearer(request.headers.get("Authorization"))):
            raise web.HTTPForbidden(text=f"web_teleop: open this page with ?{TOKEN_QUERY}=<web.token>\n")
        return await handler(request)

    async def _index(self, request: web.Request) -> web.StreamResponse:
        response = web.FileResponse(self.web_dir / "index.html", headers={"Cache-Control": "no-store"})
        if self.token:  # the script, the style and the websocket then carry it without ?token=
            response.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict")
        return response

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if not same_origin(request.headers.get("Origin"), request.headers.get("Host")):
            raise web.HTTPForbidden(text="web_teleop: a page of another site may not drive the arm\n")
        ws = web.WebSocketResponse(heartbeat=None, max_msg_size=1 << 16)
        await ws.prepare(request)
        self._ids += 1
        page_id, page = self._ids, _Page(ws)
        page.notes.append(self.hello)
        page.wake.set()
        self.pages[page_id] = page
        self.on_page(time.monotonic(), page_id, True)
        sender = asyncio.ensure_future(self._send_loop(page))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self.on_message(time.monotonic(), page_id, msg.data)
                elif msg.type == WSMsgType.BINARY:
                    self.on_message(time.monotonic(), page_id, msg.data)
        finally:
            del self.pages[page_id]
            sender.cancel()
            self.on_page(time.monotonic(), page_id, False)
        return ws

    async def _send_loop(self, page: _Page) -> None:
        try:
            while not page.ws.closed:
                await page.wake.wait()
                page.wake.clear()
                notes, page.notes = page.notes, []
                for text in notes:
                    await page.ws.send_str(text)
                status = page.status if page.status_due else None
                frame, page.frame, page.status_due = page.frame, None, False
                if status is not None:
                    await page.ws.send_str(status)
                if frame is not None:
                    await page.ws.send_bytes(frame)
        except (ConnectionError, RuntimeError):
            pass  # the page went away; the receive loop ends too
