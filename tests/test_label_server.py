"""The labelling server over HTTP (urllib, no browser) and its label log."""

import json
import os
import threading
import urllib.error
import urllib.request

import pytest

from experiments import label as label_cli
from mrn_jax.human import (DuplicateLabel, LabelLog, LabelServer,
                               log_path, pair_video_paths)
from mrn_jax.human.ranges import Unsatisfiable, byte_range

TOKEN = "test-token-1234"
VIDEO_BYTES = bytes(range(256)) * 8  # any bytes will do without a browser


def _fake_pair(workdir, session, pair):
  paths = pair_video_paths(str(workdir), session, pair)
  for path in paths:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
      f.write(VIDEO_BYTES)
  return paths


def _request(server, path, body=None, token=TOKEN, headers=None):
  """(status, headers, body bytes) of one request to the server."""
  base = server.url.split("/?")[0]
  headers = dict(headers or {})
  if token is not None:
    headers["X-Label-Token"] = token
  data = None if body is None else (
      body if isinstance(body, bytes) else json.dumps(body).encode())
  req = urllib.request.Request(base + path, data=data, headers=headers)
  try:
    with urllib.request.urlopen(req, timeout=10) as f:
      return f.status, f.headers, f.read()
  except urllib.error.HTTPError as e:
    return e.code, e.headers, e.read()


def _post_label(server, session, pair, label):
  status, _, body = _request(server, "/api/label",
                             {"session": session, "pair": pair,
                              "label": label})
  return status, json.loads(body)


@pytest.fixture
def server(tmp_path):
  """A server with session 0 open: 3 pairs, pairs 0 and 1 ready."""
  s = LabelServer(str(tmp_path), token=TOKEN,
                  log=LabelLog(log_path(str(tmp_path))))
  s.start()
  s.open_session(0, 3, {"labels_left": 10, "accuracy": 0.75})
  for pair in (0, 1):
    s.add_pair(0, pair, *_fake_pair(tmp_path, 0, pair))
  yield s
  s.close()


def test_url_has_the_token_and_binds_localhost(server):
  assert server.url.startswith("http://127.0.0.1:")
  assert server.url.endswith(f"/?token={TOKEN}")
  assert LabelServer("unused")._token != LabelServer("unused")._token


@pytest.mark.parametrize("path", ["/", "/api/state", "/api/next",
                                  "/video/0/0/0.mp4", "/static/index.js",
                                  "/curve.png"])
@pytest.mark.parametrize("token", [None, "wrong-token-0000"])
def test_requests_without_the_right_token_get_403(server, path, token):
  status, _, body = _request(server, path, token=token)
  assert status == 403
  assert "token" in json.loads(body)["error"]


def test_a_post_without_the_token_is_refused_and_not_logged(server):
  status, _, _ = _request(server, "/api/label",
                          {"session": 0, "pair": 0, "label": "left"},
                          token=None)
  assert status == 403
  assert server.log.load() == []


def test_token_in_the_query_is_accepted_and_the_page_links_carry_it(server):
  status, headers, body = _request(server, f"/?token={TOKEN}", token=None)
  assert status == 200 and headers["Content-Type"].startswith("text/html")
  page = body.decode()
  assert f"/static/index.js?token={TOKEN}" in page
  assert "__TOKEN__" not in page
  for asset, kind in (("index.js", "text/javascript"),
                      ("index.css", "text/css")):
    status, headers, _ = _request(server, f"/static/{asset}?token={TOKEN}",
                                  token=None)
    assert status == 200 and headers["Content-Type"].startswith(kind)


@pytest.mark.parametrize("body, status, reason", [
    ({"session": 0, "pair": 0, "label": "maybe"}, 400, "label must be"),
    ({"session": 0, "pair": 0, "label": 1.0}, 400, "label must be"),
    ({"session": 0, "pair": 7, "label": "left"}, 404, "no pair 7"),
    ({"session": 0, "pair": 2, "label": "left"}, 404, "not ready"),
    ({"session": 3, "pair": 0, "label": "left"}, 400, "session 3 is not open"),
    ({"session": 0, "pair": "0", "label": "left"}, 400, "pair must be"),
    ({"session": 0, "label": "left"}, 400, "lacks pair"),
    ([0, 0, "left"], 400, "JSON object"),
    (b"{not json", 400, "not JSON"),
])
def test_bad_labels_get_4xx_with_the_reason(server, body, status, reason):
  got, _, answer = _request(server, "/api/label", body)
  assert got == status
  assert reason in json.loads(answer)["error"]
  assert server.log.load() == []


def test_a_good_label_is_logged_and_counted(server):
  status, answer = _post_label(server, 0, 1, "right")
  assert status == 200 and answer["ok"]
  assert answer["value"] == 1.0 and answer["labels_left"] == 9
  assert answer["pairs_remaining"] == 2
  (record,) = server.log.load()
  assert (record["session"], record["pair"], record["label"],
          record["value"], record["source"]) == (0, 1, "right", 1.0, "web")
  state = json.loads(_request(server, "/api/state")[2])
  assert state["pairs_labelled"] == 1 and state["pairs_ready"] == 2
  assert state["accuracy"] == 0.75 and state["status"] == "labelling"


def test_skip_costs_no_budget(server):
  status, answer = _post_label(server, 0, 0, "skip")
  assert status == 200 and answer["value"] is None
  assert answer["labels_left"] == 10


def test_a_duplicate_gets_409_and_the_log_holds_one_line(server):
  assert _post_label(server, 0, 0, "left")[0] == 200
  status, answer = _post_label(server, 0, 0, "right")
  assert status == 409 and "already labelled" in answer["error"]
  with open(server.log.path) as f:
    assert len(f.readlines()) == 1
  assert server.log.labels_for(0) == {0: "left"}


def test_two_threads_posting_the_same_pair_count_once(server):
  barrier = threading.Barrier(8)
  statuses = []

  def post(label):
    barrier.wait()
    statuses.append(_post_label(server, 0, 0, label)[0])

  threads = [threading.Thread(target=post, args=(label,))
             for label in ["left", "right", "equal", "skip"] * 2]
  for t in threads:
    t.start()
  for t in threads:
    t.join()
  assert sorted(statuses) == [200] + [409] * 7
  assert len(server.log.load()) == 1


def test_next_gives_the_lowest_unlabelled_ready_pair(server):
  def next_pair():
    return json.loads(_request(server, "/api/next")[2])["pair"]

  assert next_pair()["pair"] == 0
  assert next_pair()["videos"] == ["/video/0/0/0.mp4", "/video/0/0/1.mp4"]
  _post_label(server, 0, 0, "left")
  assert next_pair()["pair"] == 1
  _post_label(server, 0, 1, "left")
  assert next_pair() is None
  state = json.loads(_request(server, "/api/state")[2])
  assert state["status"] == "rendering" and state["waiting"]


def test_wait_for_labels_returns_when_the_last_pair_is_labelled(server,
                                                               tmp_path):
  result = {}
  waiter = threading.Thread(
      target=lambda: result.update(server.wait_for_labels(0, timeout=20)))
  waiter.start()
  _post_label(server, 0, 0, "left")
  _post_label(server, 0, 1, "equal")
  server.add_pair(0, 2, *_fake_pair(tmp_path, 0, 2))  # arrives while waiting
  assert waiter.is_alive()
  _post_label(server, 0, 2, "skip")
  waiter.join(timeout=10)
  assert result == {0: 0.0, 1: 0.5, 2: None}
  state = json.loads(_request(server, "/api/state")[2])
  assert state["status"] == "idle" and not state["waiting"]


def test_wait_for_labels_times_out(server):
  with pytest.raises(TimeoutError, match="3 pairs still have no label"):
    server.wait_for_labels(0, timeout=0.2)


def test_a_restarted_server_does_not_ask_labelled_pairs_again(server,
                                                             tmp_path):
  _post_label(server, 0, 0, "right")
  server.close()
  again = LabelServer(str(tmp_path), token=TOKEN,
                      log=LabelLog(log_path(str(tmp_path))))
  again.start()
  try:
    again.open_session(0, 2, {"labels_left": 10})
    for pair in (0, 1):
      again.add_pair(0, pair, *pair_video_paths(str(tmp_path), 0, pair))
    state = json.loads(_request(again, "/api/state")[2])
    assert state["pairs_labelled"] == 1 and state["labels_left"] == 9
    assert json.loads(_request(again, "/api/next")[2])["pair"]["pair"] == 1
    assert _post_label(again, 0, 0, "left")[0] == 409
    _post_label(again, 0, 1, "left")
    assert again.wait_for_labels(0, timeout=5) == {0: 1.0, 1: 0.0}
  finally:
    again.close()


def test_range_requests_get_206_with_the_right_bytes(server):
  size = len(VIDEO_BYTES)
  status, headers, body = _request(server, "/video/0/1/1.mp4")
  assert status == 200 and body == VIDEO_BYTES
  assert headers["Content-Type"] == "video/mp4"
  assert headers["Accept-Ranges"] == "bytes"
  for spec, first, last in (("bytes=100-199", 100, 199),
                            ("bytes=1000-", 1000, size - 1),
                            ("bytes=-10", size - 10, size - 1),
                            ("bytes=2000-99999", 2000, size - 1)):
    status, headers, body = _request(server, "/video/0/1/1.mp4",
                                     headers={"Range": spec})
    assert status == 206, spec
    assert headers["Content-Range"] == f"bytes {first}-{last}/{size}"
    assert body == VIDEO_BYTES[first:last + 1]
  status, headers, _ = _request(server, "/video/0/1/1.mp4",
                                headers={"Range": f"bytes={size}-"})
  assert status == 416 and headers["Content-Range"] == f"bytes */{size}"


def test_byte_range_parsing():
  assert byte_range(None, 10) is None
  assert byte_range("bytes=0-0", 10) == (0, 0)
  assert byte_range("bytes=0-1,4-5", 10) is None  # several: whole file
  assert byte_range("bytes=5-3", 10) is None  # invalid: ignored
  with pytest.raises(Unsatisfiable):
    byte_range("bytes=-0", 10)


def test_videos_of_unready_pairs_or_other_sessions_are_404(server):
  assert _request(server, "/video/0/2/0.mp4")[0] == 404
  assert _request(server, "/video/1/0/0.mp4")[0] == 404
  assert _request(server, "/video/0/0/2.mp4")[0] == 404


def test_the_curve_is_served_after_set_curve(server, tmp_path):
  assert _request(server, "/curve.png")[0] == 404
  png = tmp_path / "curve.png"
  png.write_bytes(b"\x89PNG fake")
  server.set_curve(str(png))
  status, headers, body = _request(server, "/curve.png?v=1")
  assert status == 200 and body == b"\x89PNG fake"
  assert headers["Content-Type"] == "image/png"
  assert json.loads(_request(server, "/api/state")[2])["curve"] == 1


def test_a_torn_last_line_is_tolerated_and_cut_off(tmp_path, capsys):
  path = str(tmp_path / "labels.jsonl")
  LabelLog(path).append(0, 0, "left")
  with open(path, "a") as f:
    f.write('{"session": 0, "pair": 1, "lab')  # the crash
  assert [r["pair"] for r in LabelLog(path).load()] == [0]
  assert "torn last line" in capsys.readouterr().err
  log = LabelLog(path)
  log.append(0, 1, "right")
  assert log.labels_for(0) == {0: "left", 1: "right"}


def test_a_whole_last_record_missing_its_newline_is_kept(tmp_path):
  path = str(tmp_path / "labels.jsonl")
  with open(path, "w") as f:
    f.write('{"session": 2, "pair": 0, "label": "equal"}')
  log = LabelLog(path)
  log.append(2, 1, "skip")
  assert log.labels_for(2) == {0: "equal", 1: "skip"}


def test_the_log_refuses_duplicates(tmp_path):
  log = LabelLog(str(tmp_path / "labels.jsonl"))
  log.append(0, 0, "left")
  with pytest.raises(DuplicateLabel):
    log.append(0, 0, "left")
  with pytest.raises(DuplicateLabel):  # also after reopening
    LabelLog(log.path).append(0, 0, "right")


def test_export_import_round_trip(tmp_path):
  source = LabelLog(str(tmp_path / "a" / "labels.jsonl"))
  for pair, label in enumerate(["left", "right", "equal", "skip"]):
    source.append(1, pair, label)
  out = str(tmp_path / "out.jsonl")
  assert source.export(out) == 4
  target = LabelLog(str(tmp_path / "b" / "labels.jsonl"))
  problems = []
  assert target.import_labels(out, problems.append) == 4
  assert target.load() == source.load() and problems == []
  assert target.import_labels(out, problems.append) == 0
  assert len(problems) == 4 and all("ignored" in p for p in problems)


def test_import_rejects_bad_records_with_the_reason(tmp_path):
  path = tmp_path / "in.jsonl"
  path.write_text("\n".join([
      '{"session": 0, "pair": 0, "label": "left"}',
      '{"session": 0, "pair": 1, "label": "sideways"}',
      '{"session": -1, "pair": 2, "label": "left"}',
      '{"session": 0, "pair": 3, "label": "left", "value": 1.0}',
      'not json',
      '{"session": 0, "pair": 0, "label": "right"}',
  ]) + "\n")
  log = LabelLog(str(tmp_path / "labels.jsonl"))
  problems = []
  assert log.import_labels(str(path), problems.append) == 1
  assert log.labels_for(0) == {0: "left"}
  assert [p.split(": ")[1].split(",")[0] for p in problems] == [
      "rejected", "rejected", "rejected", "rejected", "ignored"]
  assert "label must be one of" in problems[0]
  assert "does not match" in problems[2]


def test_mrn_label_serves_stored_pairs_without_a_label(tmp_path):
  workdir = str(tmp_path)
  for session, pairs in ((0, (0, 1)), (1, (0,))):
    for pair in pairs:
      _fake_pair(tmp_path, session, pair)
  LabelLog(log_path(workdir)).append(0, 0, "left")
  assert label_cli.stored_pairs(workdir) == {0: [0, 1], 1: [0]}
  server = LabelServer(workdir, token=TOKEN)
  server.start()
  done = []
  worker = threading.Thread(target=lambda: done.append(
      label_cli.label_stored_pairs(server, workdir, timeout=20)))
  worker.start()
  try:
    for session, pair in ((0, 1), (1, 0)):
      for _ in range(100):
        answer = json.loads(_request(server, "/api/next")[2])["pair"]
        if answer and answer["session"] == session:
          break
        worker.join(0.05)
      assert answer["pair"] == pair
      assert _post_label(server, session, pair, "right")[0] == 200
    worker.join(10)
    assert done == [2]
  finally:
    server.close()


def test_mrn_label_exports_and_imports(tmp_path, capsys):
  LabelLog(log_path(str(tmp_path / "x"))).append(0, 0, "equal")
  out = str(tmp_path / "x.jsonl")
  assert label_cli.main(["--workdir", str(tmp_path / "x"),
                         "--export", out]) == 0
  assert label_cli.main(["--workdir", str(tmp_path / "y"),
                         "--import", out]) == 0
  assert "imported 1 labels" in capsys.readouterr().out
  assert LabelLog(log_path(str(tmp_path / "y"))).labels_for(0) == {0: "equal"}
