"""Label a run's stored query pairs offline: ``mrn-label --workdir runs/x``.

Serves every pair under ``<workdir>/labelling/session_<k>/pair_<i>_{0,1}.mp4``
that has no label in ``<workdir>/labels.jsonl`` yet, one session after
another, and exits when all are labelled. A relaunched trainer reuses the
labels (a session's labelled pairs are not asked again).

Examples::

  mrn-label --workdir runs/x                  # prints the page's URL
  mrn-label --workdir runs/x --port 8765
  mrn-label --workdir runs/x --export labels_x.jsonl
  mrn-label --workdir runs/y --import labels_x.jsonl
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import sys

from mrn_jax.human import LabelLog, LabelServer, log_path, pair_video_paths

_PAIR = re.compile(r"session_(\d+)[/\\]pair_(\d+)_0\.mp4$")


def stored_pairs(workdir: str) -> dict[int, list[int]]:
  """``{session: [pair, ...]}`` of the pairs with both videos on disk."""
  found: dict[int, list[int]] = {}
  pattern = os.path.join(workdir, "labelling", "session_*", "pair_*_0.mp4")
  for path in glob.glob(pattern):
    match = _PAIR.search(path)
    if not match:
      continue
    session, pair = map(int, match.groups())
    if all(os.path.isfile(p) for p in pair_video_paths(workdir, session, pair)):
      found.setdefault(session, []).append(pair)
  return {s: sorted(found[s]) for s in sorted(found)}


def label_stored_pairs(server: LabelServer, workdir: str,
                       timeout: float | None = None) -> int:
  """Asks for every stored pair without a label; returns how many were asked.

  Each session opens with ``num_pairs`` = its highest stored pair + 1; a
  pair whose videos are missing is not asked (it is not waited for).
  """
  asked = 0
  for session, pairs in stored_pairs(workdir).items():
    todo = [p for p in pairs if not server.log.has(session, p)]
    if not todo:
      continue
    server.open_session(session, pairs[-1] + 1,
                        {"mode": "offline", "stored_sessions":
                         len(stored_pairs(workdir))})
    for pair in todo:
      server.add_pair(session, pair, *pair_video_paths(workdir, session, pair))
    server.wait_for_labels(session, timeout, pairs=todo)
    asked += len(todo)
  return asked


def main(argv=None) -> int:
  """The ``mrn-label`` console script."""
  parser = argparse.ArgumentParser(prog="mrn-label",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--workdir", required=True, help="the run directory")
  parser.add_argument("--host", default="127.0.0.1", help="address to bind")
  parser.add_argument("--port", type=int, default=0,
                      help="port to bind (0: a free one)")
  parser.add_argument("--export", metavar="OUT.jsonl",
                      help="write the run's labels to this file and exit")
  parser.add_argument("--import", dest="import_path", metavar="IN.jsonl",
                      help="add this file's labels to the run's and exit")
  args = parser.parse_args(argv)
  log = LabelLog(log_path(args.workdir))
  if args.export:
    print(f"exported {log.export(args.export)} labels to {args.export}")
    return 0
  if args.import_path:
    added = log.import_labels(args.import_path)
    print(f"imported {added} labels into {log.path}")
    return 0
  if not stored_pairs(args.workdir):
    print(f"no stored pairs under {args.workdir}/labelling", file=sys.stderr)
    return 2
  server = LabelServer(args.workdir, host=args.host, port=args.port, log=log)
  server.start()
  try:
    asked = label_stored_pairs(server, args.workdir)
  except KeyboardInterrupt:
    print("stopped; the labels given so far are in the log", file=sys.stderr)
    return 130
  finally:
    server.close()
  print(f"labelled {asked} pairs; the labels are in {log.path}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
