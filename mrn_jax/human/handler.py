"""HTTP routes of the labelling page (standard library ``http.server``).

Every request must carry the run's token, as ``?token=`` or as the
``X-Label-Token`` header; the page is served with the token written into its
asset links, and its script sends the header. Errors are JSON
``{"ok": false, "error": <reason>}`` with a 4xx status.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler
from urllib.parse import parse_qs, urlsplit

from mrn_jax.human.board import LabelBoard, LabelRejected
from mrn_jax.human.ranges import Unsatisfiable, byte_range, copy_range

STATIC_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                          "static")
STATIC_TYPES = {"index.js": "text/javascript; charset=utf-8",
                "index.css": "text/css; charset=utf-8"}
TOKEN_HEADER = "X-Label-Token"
MAX_BODY = 4096
_VIDEO = re.compile(r"^/video/(\d+)/(\d+)/([01])\.mp4$")
_PAGE_POLICY = ("default-src 'self'; img-src 'self' data:; media-src 'self'; "
                "object-src 'none'; base-uri 'none'")


class LabelHandler(BaseHTTPRequestHandler):
  """Serves the page, its API and the videos of the board's open session.

  ``self.server`` carries ``board`` (a ``LabelBoard``) and ``token``.
  """

  protocol_version = "HTTP/1.1"
  server_version = "mrn-label"
  sys_version = ""

  def log_message(self, format, *args):  # noqa: A002 (the base's name)
    """Quiet: the trainer's console is for the trainer."""

  @property
  def board(self) -> LabelBoard:
    return self.server.board

  def do_GET(self):  # noqa: N802 (the base's name)
    self._answer(self._get)

  def do_POST(self):  # noqa: N802
    body = self._read_body()
    if body is not None:
      self._answer(lambda path: self._post(path, body))

  def _answer(self, route) -> None:
    url = urlsplit(self.path)
    self.query = parse_qs(url.query)
    try:
      if not self._has_token():
        raise LabelRejected(403, "missing or wrong token: open the URL the "
                            "trainer printed (it ends in ?token=...)")
      route(url.path)
    except LabelRejected as e:
      self._send_json(e.status, {"ok": False, "error": e.reason})
    except (BrokenPipeError, ConnectionResetError):
      self.close_connection = True  # the browser dropped a video request
    except Exception as e:  # pylint: disable=broad-except
      self._send_json(500, {"ok": False, "error": f"{type(e).__name__}: {e}"})

  def _has_token(self) -> bool:
    given = (self.headers.get(TOKEN_HEADER)
             or self.query.get("token", [""])[0])
    return secrets.compare_digest(given.encode(), self.server.token.encode())

  def _read_body(self) -> bytes | None:
    length = self.headers.get("Content-Length")
    if length is None or not length.isdigit():
      self.close_connection = True
      self._send_json(411, {"ok": False, "error": "Content-Length required"})
      return None
    if int(length) > MAX_BODY:
      self.close_connection = True
      self._send_json(413, {"ok": False,
                            "error": f"body over {MAX_BODY} bytes"})
      return None
    return self.rfile.read(int(length))

  def _get(self, path: str) -> None:
    if path in ("/", "/index.html"):
      return self._send_page()
    if path.startswith("/static/") and path[8:] in STATIC_TYPES:
      name = path[8:]
      return self._send_file(os.path.join(STATIC_DIR, name),
                             STATIC_TYPES[name])
    if path == "/api/state":
      return self._send_json(200, self.board.state())
    if path == "/api/next":
      return self._send_json(200, {"pair": self.board.next_pair(),
                                   "state": self.board.state()})
    if path == "/curve.png":
      curve = self.board.curve_path()
      if curve is None or not os.path.isfile(curve):
        raise LabelRejected(404, "no learning curve yet (one is shown after "
                            "the first session)")
      return self._send_file(curve, "image/png")
    match = _VIDEO.match(path)
    if match:
      return self._send_video(*map(int, match.groups()))
    raise LabelRejected(404, f"no such page: {path}")

  def _post(self, path: str, body: bytes) -> None:
    if path != "/api/label":
      raise LabelRejected(404, f"no such endpoint: POST {path}")
    try:
      request = json.loads(body)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
      raise LabelRejected(400, f"body is not JSON: {e}") from None
    if not isinstance(request, dict):
      raise LabelRejected(400, "body must be a JSON object "
                          "{session, pair, label}")
    missing = [k for k in ("session", "pair", "label") if k not in request]
    if missing:
      raise LabelRejected(400, f"body lacks {', '.join(missing)}")
    record = self.board.label(request["session"], request["pair"],
                              request["label"])
    self._send_json(200, {"ok": True, **record})

  def _send_video(self, session: int, pair: int, side: int) -> None:
    path = self.board.video(session, pair, side)
    if path is None or not os.path.isfile(path):
      raise LabelRejected(404, f"session {session} pair {pair} has no "
                          f"video {side} (not open or not ready)")
    self._send_file(path, "video/mp4")

  def _send_page(self) -> None:
    with open(os.path.join(STATIC_DIR, "index.html"), encoding="utf-8") as f:
      page = f.read().replace("__TOKEN__", self.server.token)
    self._send_bytes(200, page.encode(), "text/html; charset=utf-8",
                     {"Content-Security-Policy": _PAGE_POLICY})

  def _send_file(self, path: str, content_type: str) -> None:
    size = os.path.getsize(path)
    try:
      span = byte_range(self.headers.get("Range"), size)
    except Unsatisfiable:
      return self._send_bytes(416, b"", content_type,
                              {"Content-Range": f"bytes */{size}"})
    first, last = span or (0, size - 1)
    self.send_response(206 if span else 200)
    self._common_headers(content_type, last - first + 1)
    self.send_header("Accept-Ranges", "bytes")
    if span:
      self.send_header("Content-Range", f"bytes {first}-{last}/{size}")
    self.end_headers()
    with open(path, "rb") as f:
      copy_range(f, self.wfile, first, last - first + 1)

  def _send_json(self, status: int, payload: dict) -> None:
    self._send_bytes(status, json.dumps(payload).encode(),
                     "application/json")

  def _send_bytes(self, status: int, data: bytes, content_type: str,
                  headers: dict | None = None) -> None:
    self.send_response(status, HTTPStatus(status).phrase)
    self._common_headers(content_type, len(data))
    for key, value in (headers or {}).items():
      self.send_header(key, value)
    self.end_headers()
    self.wfile.write(data)

  def _common_headers(self, content_type: str, length: int) -> None:
    self.send_header("Content-Type", content_type)
    self.send_header("Content-Length", str(length))
    self.send_header("Cache-Control", "no-cache")
    self.send_header("X-Content-Type-Options", "nosniff")
    self.send_header("Referrer-Policy", "no-referrer")
