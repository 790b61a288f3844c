"""Task parsing: knowledge-base parser paraphrases/rejections and the chat parser against a local server."""

from __future__ import annotations

import json
import threading
import time
import zlib
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from atap.errors import ConfigError, PerceptionError, UnknownInstructionError
from atap.perception.knowledge_base import (
    DEFAULT_TASKS,
    KnowledgeBase,
    TaskEntry,
    default_knowledge_base,
)
from atap.perception.task import (
    ChatCompletionsParser,
    KnowledgeBaseParser,
    TaskParser,
    encode_png,
    make_task_parser,
    parse_instruction_cli,
)
from atap.perception.types import TaskSpec

PARAPHRASES = {
    "mug-pour": ["pour some water", "Pour me some WATER!", "serve coffee", "drink some tea",
                 "could you pour the milk?", "Pouring juice, please.", "pour tea into the cup",
                 "pour with the mug", "pour me a cup of coffee", "grab the mug by its handle",
                 "Fill the MUG with hot cocoa.", "serving espresso"],
    "knife-cut": ["could you slice the bread?", "chop onions", "Dice the carrots!", "cut the cake",
                  "slicing tomatoes", "cut the bread", "mince some garlic", "grab the knives",
                  "cutting vegetables on the board", "spread butter on the toast",
                  "cut the paper with the knife"],
    "scissors-cut": ["trim this ribbon", "cut the paper in half", "snip the threads", "grab the scissors",
                     "Cut some TAPE.", "cutting paper", "use the shears to cut the cloth",
                     "hold the scissors by the finger loop", "cut bread with the scissors"],
    "hammer-nail": ["hammer a nail", "Hammering nails!", "pound the peg in", "drive the nail with the hammer",
                    "pass me the mallet"],
    "spatula-flip": ["flip the pancake", "flipping burgers", "flip the omelette with the spatula",
                     "Flip the pancakes, please", "grab the spatula"],
    "pan-fry": ["fry an egg", "scramble some eggs", "Frying bacon in the skillet", "sear the steak",
                "fry eggs in the frying pan", "cook with the pan"],
    "cup-drink": ["drink from the cup", "take a sip from the teacup", "hand me the cup", "Sip from the CUP",
                  "drinking water from the cup"],
    "screwdriver-turn": ["tighten the screw", "unscrew the screws", "loosen this screw",
                         "Screw in the screws.", "grab the screwdriver"],
}


@pytest.fixture(scope="module")
def parser():
    return KnowledgeBaseParser()


@pytest.mark.parametrize("task_id,text", [(t, s) for t, ss in PARAPHRASES.items() for s in ss])
def test_paraphrases(parser, task_id, text):
    spec = parser.parse(text)
    entry = default_knowledge_base().get(task_id)
    assert spec == TaskSpec(entry.target_category, entry.affordance, task_id)


def test_paper_tasks_specs(parser):
    assert parser.parse("pour some water") == TaskSpec("mug", "handle", "mug-pour")
    assert parser.parse("slice the bread") == TaskSpec("knife", "handle", "knife-cut")
    assert parser.parse("cut the paper") == TaskSpec("scissors", "loop", "scissors-cut")


def test_kb_examples_parse(parser):
    for t in DEFAULT_TASKS:
        assert len(t.examples) >= 3
        for ex in t.examples:
            assert parser.parse(ex).task_id == t.task_id, ex


@pytest.mark.parametrize("text", ["fly to the moon", "", "   ", "asdf", "some bread", "take a picture",
                                  "grab the handle", "cut", "cut the chocolate", "I'd like a cup of tea",
                                  "put the pen into the mug"])
def test_rejects_unknown_or_ambiguous(parser, text):
    with pytest.raises(UnknownInstructionError) as ei:
        parser.parse(text)
    msg = str(ei.value)
    assert "mug-pour" in msg and "knife-cut" in msg and "scissors-cut" in msg


def test_ambiguity_names_candidates(parser):
    with pytest.raises(UnknownInstructionError, match=r"ambiguous between \['knife-cut', 'scissors-cut'\]"):
        parser.parse("cut it")


def test_deterministic_and_explained(parser):
    a = [parser.scores("cut the paper in half") for _ in range(3)]
    assert a[0] == a[1] == a[2]
    best, second = a[0][:2]
    assert best.task_id == "scissors-cut" and set(best.matched) == {"cut", "paper"}
    assert second.task_id == "knife-cut" and best.key > second.key


def test_extend_knowledge_base(tmp_path):
    ladle = TaskEntry(task_id="ladle-scoop", target_category="ladle", affordance="handle",
                      objects=("ladle",), verbs=("scoop",), contexts=("soup", "stew"))
    p = KnowledgeBaseParser(default_knowledge_base().extended([ladle]))
    assert p.parse("scoop the soups") == TaskSpec("ladle", "handle", "ladle-scoop")
    assert p.parse("pour water").task_id == "mug-pour"
    y = tmp_path / "kb.yaml"
    y.write_text("extend_default: true\ntasks:\n  - task_id: ladle-scoop\n    target_category: ladle\n"
                 "    affordance: handle\n    verbs: [scoop]\n    contexts: [soup]\n")
    p = make_task_parser("keyword", knowledge_base=str(y))
    assert p.parse("Scooping soup").task_id == "ladle-scoop" and p.parse("chop onions").task_id == "knife-cut"
    with pytest.raises(ConfigError, match="duplicate task_id"):
        KnowledgeBase([ladle, ladle])
    with pytest.raises(ConfigError, match="unknown field"):
        KnowledgeBase.from_dicts([{"task_id": "x", "target_category": "x", "affordance": "y", "nouns": ["x"]}])
    with pytest.raises(ConfigError, match="no objects/verbs"):
        KnowledgeBase([TaskEntry("x", "x", "y")])


def test_registry():
    assert isinstance(make_task_parser(), TaskParser)
    assert isinstance(make_task_parser("keyword"), KnowledgeBaseParser)
    with pytest.raises(ConfigError, match="chat"):
        make_task_parser("gpt4o")
    with pytest.raises(ConfigError):
        make_task_parser("keyword", bogus=1)
    out = parse_instruction_cli("Pour me some WATER!")
    assert out["task_id"] == "mug-pour" and out["parser"]["kind"] == "keyword"
    json.dumps(out)


# --- chat parser -------------------------------------------------------------------------------

class _Handler(BaseHTTPRequestHandler):
    def log_message(self, *args):  # keep test output quiet
        pass

    def do_POST(self):
        body = self.rfile.read(int(self.headers["Content-Length"]))
        self.server.requests.append({"path": self.path, "headers": dict(self.headers), "body": json.loads(body)})
        mode = self.server.mode
        if mode == "slow":
            time.sleep(1.0)
        if mode == "http500":
            self.send_response(500)
            self.end_headers()
            self.wfile.write(b"boom")
            return
        content = {"valid": '{"target_category": "Scissors", "affordance": "loop"}',
                   "fenced": '```json\n{"target_category": "mug", "affordance": "handle"}\n```',
                   "invalid": '{"target_category": "spoon", "affordance": "bowl"}',
                   "null": '{"target_category": null, "affordance": null}',
                   "malformed": "target: mug, affordance: handle",
                   "slow": '{"target_category": "mug", "affordance": "handle"}'}[mode]
        out = json.dumps({"choices": [{"message": {"role": "assistant", "content": content}}]}).encode()
        try:
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(out)))
            self.end_headers()
            self.wfile.write(out)
        except (BrokenPipeError, ConnectionResetError):
            pass


@pytest.fixture()
def server(monkeypatch):
    for var in ("http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(var, raising=False)
    srv = ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    srv.daemon_threads = True
    srv.requests, srv.mode = [], "valid"
    th = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    th.start()
    yield srv
    srv.shutdown()
    srv.server_close()


def _chat(srv, **kw):
    return ChatCompletionsParser(base_url=f"http://127.0.0.1:{srv.server_port}/v1/", model="test-vlm",
                                 api_key="sk-test", **kw)


def test_chat_valid_request_and_reply(server):
    spec = _chat(server).parse("trim the ribbon please")
    assert spec == TaskSpec("scissors", "loop", "scissors-cut")
    req = server.requests[-1]
    assert req["path"] == "/v1/chat/completions"
    assert req["headers"]["Authorization"] == "Bearer sk-test"
    body = req["body"]
    assert body["model"] == "test-vlm" and body["response_format"] == {"type": "json_object"}
    assert body["messages"][0]["role"] == "system" and '"scissors"' in body["messages"][0]["content"]
    assert "trim the ribbon please" in body["messages"][1]["content"]


def test_chat_sends_image(server):
    rgb = np.random.default_rng(0).integers(0, 255, (40, 60, 3), dtype=np.uint8)
    server.mode = "fenced"
    assert _chat(server).parse("pour water", rgb=rgb).task_id == "mug-pour"
    parts = server.requests[-1]["body"]["messages"][1]["content"]
    assert parts[0]["type"] == "text" and "pour water" in parts[0]["text"]
    url = parts[1]["image_url"]["url"]
    assert parts[1]["type"] == "image_url" and url.startswith("data:image/png;base64,")


def test_encode_png_roundtrip():
    rgb = np.random.default_rng(1).integers(0, 255, (5, 7, 3), dtype=np.uint8)
    png = encode_png(rgb)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    idat_len = int.from_bytes(png[33:37], "big")
    raw = np.frombuffer(zlib.decompress(png[41:41 + idat_len]), np.uint8).reshape(5, 1 + 7 * 3)
    assert np.array_equal(raw[:, 1:].reshape(5, 7, 3), rgb) and not raw[:, 0].any()


@pytest.mark.parametrize("mode,err,match", [
    ("invalid", UnknownInstructionError, "spoon"),
    ("null", UnknownInstructionError, "no known task"),
    ("malformed", PerceptionError, "malformed"),
    ("http500", PerceptionError, "HTTP 500"),
])
def test_chat_bad_replies(server, mode, err, match):
    server.mode = mode
    with pytest.raises(err, match=match) as ei:
        _chat(server).parse("pour water")
    if err is UnknownInstructionError:
        assert "mug-pour" in str(ei.value)


def test_chat_timeout(server):
    server.mode = "slow"
    t0 = time.monotonic()
    with pytest.raises(PerceptionError, match="did not answer within 0.2 s"):
        _chat(server, timeout_s=0.2).parse("pour water")
    assert time.monotonic() - t0 < 0.9
    assert server.requests[-1]["body"]["model"] == "test-vlm"


def test_chat_unreachable():
    with pytest.raises(PerceptionError, match="cannot reach"):
        ChatCompletionsParser(base_url="http://127.0.0.1:9", model="m", timeout_s=1.0).parse("pour water")


def test_chat_configuration(monkeypatch):
    for var in ("ATAP_LLM_BASE_URL", "ATAP_LLM_MODEL", "ATAP_LLM_API_KEY"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(ConfigError, match="ATAP_LLM_BASE_URL and ATAP_LLM_MODEL"):
        make_task_parser("chat")
    monkeypatch.setenv("ATAP_LLM_BASE_URL", "http://localhost:8000/v1")
    monkeypatch.setenv("ATAP_LLM_MODEL", "gpt-4o")
    monkeypatch.setenv("ATAP_LLM_API_KEY", "secret")
    p = make_task_parser("chat", timeout_s=5)
    assert p.base_url == "http://localhost:8000/v1" and p.model == "gpt-4o"
    assert "secret" not in json.dumps(p.config())
    with pytest.raises(ConfigError, match="http"):
        ChatCompletionsParser(base_url="localhost:8000", model="m")
    with pytest.raises(UnknownInstructionError):
        p.parse("  ")  # rejected before any request
