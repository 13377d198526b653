"""The labelling web server: the page, its API and a session board.

Typical use by a trainer::

  server = LabelServer(workdir, log=LabelLog(log_path(workdir)))
  server.start()                       # prints http://127.0.0.1:<port>/?token=
  server.open_session(k, num_pairs, {"labels_left": 90, "accuracy": 0.8})
  server.add_pair(k, i, *pair_video_paths(workdir, k, i))   # as each is ready
  values = server.wait_for_labels(k)   # {pair: 0.0 | 0.5 | 1.0 | None}
  server.set_curve("curve.png")
  server.close()
"""

from __future__ import annotations

import re
import secrets
import socket
import threading
from http.server import ThreadingHTTPServer

from mrn_jax.human.board import LabelBoard
from mrn_jax.human.handler import LabelHandler
from mrn_jax.human.labels import LabelLog, log_path

_TOKEN = re.compile(r"^[A-Za-z0-9_-]{8,}$")


class _HTTPServer(ThreadingHTTPServer):
  """``ThreadingHTTPServer`` that carries the board and token to handlers."""

  daemon_threads = True

  def __init__(self, address, board: LabelBoard, token: str):
    self.board = board
    self.token = token
    super().__init__(address, LabelHandler)


def check_address(host: str, port: int) -> None:
  """Raises ``OSError`` when ``(host, port)`` cannot be bound now (a port
  taken by another program); port 0 (any free one) always can."""
  if port == 0:
    return
  with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server
    s.bind((host, port))


def port_error(host: str, port: int, error: OSError) -> str:
  """The one line for a label server's address that cannot be bound
  (``config.human.host`` and ``config.human.port``)."""
  return (f"config.human.port: {host}:{port} cannot be bound "
          f"({error.strerror or error}); choose another port, or 0 for any "
          "free one")


class LabelServer:
  """Serves query pairs to a person and collects their labels.

  Binds ``host`` (127.0.0.1 by default; port 0 picks a free one) and refuses
  every request without ``token`` (a fresh ``secrets.token_urlsafe(16)``
  unless given). Labels go to ``log`` as they are given.
  """

  def __init__(self, workdir: str, *, host: str = "127.0.0.1", port: int = 0,
               token: str | None = None, log: LabelLog | None = None):
    """Prepares the server; ``start`` binds and serves.

    Args:
      workdir: the run directory (its ``labels.jsonl`` is the default log).
      host: the address to bind.
      port: the port to bind; 0 picks a free one.
      token: the secret every request must carry (letters, digits, ``_``,
        ``-``; at least 8).
      log: the label log; ``LabelLog(<workdir>/labels.jsonl)`` if omitted.
    """
    token = secrets.token_urlsafe(16) if token is None else token
    if not _TOKEN.match(token):
      raise ValueError("token must be >= 8 URL-safe characters "
                       "(A-Z a-z 0-9 _ -)")
    self.workdir = workdir
    self.log = log if log is not None else LabelLog(log_path(workdir))
    self.board = LabelBoard(self.log)
    self._address = (host, port)
    self._token = token
    self._httpd: _HTTPServer | None = None
    self._thread: threading.Thread | None = None
    self.url: str | None = None

  def start(self) -> str:
    """Binds, serves in a daemon thread, prints and returns the page's URL."""
    if self._httpd is None:
      self._httpd = _HTTPServer(self._address, self.board, self._token)
      host, port = self._httpd.server_address[:2]
      self.url = f"http://{host}:{port}/?token={self._token}"
      self._thread = threading.Thread(target=self._httpd.serve_forever,
                                      args=(0.05,), name="label-server",
                                      daemon=True)
      self._thread.start()
      print(f"labelling page: {self.url}", flush=True)
    return self.url

  def open_session(self, session: int, num_pairs: int,
                   info: dict | None = None) -> None:
    """Starts a feedback session of ``num_pairs`` pairs (``0..num_pairs-1``).

    ``info`` is shown on the page: ``labels_left`` (the budget as the
    session opens), ``accuracy`` (the reward model's, so far) and any other
    keys. Pairs already labelled in the log are not asked again.
    """
    self.board.open_session(session, num_pairs, info or {})

  def add_pair(self, session: int, pair: int, video0_path: str,
               video1_path: str) -> None:
    """Makes a pair askable (thread-safe; call as each pair is rendered)."""
    self.board.add_pair(session, pair, video0_path, video1_path)

  def update_info(self, session: int, **info) -> None:
    """Changes what the page shows about the open session."""
    self.board.update_info(session, **info)

  def wait_for_labels(self, session: int, timeout: float | None = None,
                      pairs=None) -> dict[int, float | None]:
    """Blocks until every pair of ``session`` (or of ``pairs``) has a label.

    Returns:
      ``{pair: value}``, where value is the probability that segment 1 is
      preferred (0.0, 0.5, 1.0), or ``None`` for a skip.

    Raises:
      TimeoutError: after ``timeout`` seconds without all labels.
      RuntimeError: the server was closed while waiting.
    """
    return self.board.wait_for_labels(session, timeout, pairs)

  def fail(self, reason: str) -> None:
    """Shows on the page that the run stopped, and why (one line); no pair
    is asked any more."""
    self.board.fail(reason)

  def set_curve(self, png_path: str) -> None:
    """Shows this learning-curve image on the page (call after a session)."""
    self.board.set_curve(png_path)

  def close(self) -> None:
    """Stops serving and wakes any ``wait_for_labels`` with an error."""
    self.board.close()
    if self._httpd is not None:
      self._httpd.shutdown()
      self._httpd.server_close()
      self._thread.join(timeout=5)
      self._httpd = None

  def __enter__(self) -> "LabelServer":
    self.start()
    return self

  def __exit__(self, *exc) -> None:
    self.close()
