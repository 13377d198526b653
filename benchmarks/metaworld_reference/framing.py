"""Arrays over a pipe between the project side and the reference venv."""

import io

import numpy as np


def read_array(stream):
  """One array framed as an 8-byte little-endian length and ``.npy`` bytes;
  ``None`` at the end of the stream."""
  header = stream.read(8)
  if len(header) < 8:
    return None
  return np.load(io.BytesIO(stream.read(int.from_bytes(header, "little"))))


def write_array(stream, array):
  buffer = io.BytesIO()
  np.save(buffer, np.asarray(array))
  stream.write(len(buffer.getvalue()).to_bytes(8, "little") + buffer.getvalue())
  stream.flush()
