"""HTTP byte ranges (RFC 9110 §14), enough for a browser's ``<video>``.

Chromium asks for ``Range: bytes=0-`` and then for later parts when it seeks
or loops; it needs ``206 Partial Content`` answers to do either.
"""

from __future__ import annotations

import re

_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


class Unsatisfiable(ValueError):
  """A range that lies wholly past the end of the file (answer 416)."""


def byte_range(header: str | None, size: int) -> tuple[int, int] | None:
  """The inclusive ``(first, last)`` bytes a ``Range`` header asks for.

  Args:
    header: the request's ``Range`` header, or ``None``.
    size: the file's length in bytes.

  Returns:
    ``None`` to send the whole file (no header, several ranges, or a form
    this server does not parse: the RFC lets a server ignore ``Range``).

  Raises:
    Unsatisfiable: the range starts at or past the end of the file.
  """
  if not header:
    return None
  match = _RANGE.match(header.strip())
  if not match or match.groups() == ("", ""):
    return None
  first, last = match.groups()
  if first == "":  # a suffix: the last N bytes
    n = int(last)
    if n == 0 or size == 0:
      raise Unsatisfiable(header)
    return max(0, size - n), size - 1
  start = int(first)
  if last != "" and int(last) < start:
    return None  # invalid, so ignored
  if start >= size:
    raise Unsatisfiable(header)
  return start, size - 1 if last == "" else min(int(last), size - 1)


def copy_range(src, dst, start: int, length: int,
               chunk: int = 1 << 16) -> None:
  """Copies ``length`` bytes from ``start`` of file ``src`` to ``dst``."""
  src.seek(start)
  while length > 0:
    data = src.read(min(chunk, length))
    if not data:
      break
    dst.write(data)
    length -= len(data)
