"""Task parsing (Sec. IV.B): instruction L (+ optional initial RGB I_0) -> target O* and affordance a*.

The paper queries GPT-4o once at episode start. Offline, the default is
:class:`KnowledgeBaseParser` (id ``"keyword"``), a deterministic scorer over the task table in
:mod:`atap.perception.knowledge_base`. :class:`ChatCompletionsParser` (id ``"chat"``) talks to any
OpenAI-compatible chat-completions endpoint when one is configured. Build either by id with
:func:`make_task_parser`.
"""

from __future__ import annotations

import base64
import json
import os
import struct
import urllib.error
import urllib.request
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from atap.errors import ConfigError, PerceptionError, UnknownInstructionError
from atap.perception.knowledge_base import KnowledgeBase, TaskEntry, default_knowledge_base, resolve_knowledge_base
from atap.perception.types import TaskSpec


@runtime_checkable
class TaskParser(Protocol):
    """Maps an instruction (and optionally the initial RGB image (H, W, 3) uint8) to a TaskSpec.

    Raises UnknownInstructionError when the instruction maps to no known task; never guesses.
    """

    def parse(self, instruction: str, rgb: np.ndarray | None = None) -> TaskSpec: ...


def _spec(entry: TaskEntry) -> TaskSpec:
    return TaskSpec(target_category=entry.target_category, affordance=entry.affordance, task_id=entry.task_id)


def _known(kb: KnowledgeBase) -> str:
    return f"Known tasks: {kb.describe()}."


# ------------------------------------------------------------------------------------------------
# Knowledge-base parser
# ------------------------------------------------------------------------------------------------

#: Evidence weight of a term by role (objects are counted separately and rank first).
ROLE_WEIGHTS = {"contexts": 2.0, "verbs": 1.0, "parts": 1.0}


@dataclass(frozen=True)
class TaskScore:
    """Evidence for one task.

    objects: distinct tool nouns mentioned as the tool (not as a destination, "into the cup", nor
        as a measure, "a cup of tea").
    evidence: sum of ROLE_WEIGHTS over distinct matched verb/context/part terms.
    own: distinct object/verb/part hits; a task with own == 0 (contexts only) is no candidate.
    matched: the matched terms, e.g. ("cut", "paper").
    """

    task_id: str
    objects: int
    evidence: float
    own: int
    matched: tuple[str, ...]

    @property
    def key(self) -> tuple[int, float]:
        """Ranking key: explicit object mentions first, then weighted evidence."""
        return (self.objects, self.evidence)


class KnowledgeBaseParser:
    """Deterministic offline parser over a :class:`KnowledgeBase` (registry id ``"keyword"``).

    Scoring: the instruction is normalised (see :meth:`KnowledgeBase.tokens`), aliases are
    rewritten, then terms are matched greedily longest-first. Each task is ranked by
    (explicit tool mentions, 2·contexts + verbs + parts); the best task wins only if it beats
    the runner-up, so "cut paper" → scissors, "cut bread" → knife, "cut it" → error.

    knowledge_base: a KnowledgeBase, a path to a YAML file for :meth:`KnowledgeBase.from_yaml`,
        or None for the built-in table.
    """

    id = "keyword"

    def __init__(self, knowledge_base: KnowledgeBase | str | Path | None = None) -> None:
        knowledge_base = resolve_knowledge_base(knowledge_base)
        self.kb = knowledge_base

    def config(self) -> dict:
        """JSON-able description of this parser (for results rows)."""
        return {"kind": self.id, "tasks": self.kb.task_ids}

    def _terms(self, instruction: str) -> list[tuple[tuple[str, ...], bool]]:
        """Matched KB terms (token tuple, not_tool) in instruction order."""
        toks = self.kb.tokens(instruction)
        # Pass 1: rewrite aliases (longest first).
        rewritten: list[tuple[str, bool]] = []
        i, n_max = 0, self.kb.max_term_len
        while i < len(toks):
            for n in range(min(n_max, len(toks) - i), 0, -1):
                seq = tuple(t for t, _ in toks[i:i + n])
                if seq in self.kb.synonyms:
                    not_tool = any(d for _, d in toks[i:i + n])
                    rewritten += [(w, not_tool) for w in self.kb.synonyms[seq]]
                    i += n
                    break
            else:
                rewritten.append(toks[i])
                i += 1
        # Pass 2: match terms (longest first, each token used once).
        out: list[tuple[tuple[str, ...], bool]] = []
        i = 0
        while i < len(rewritten):
            for n in range(min(n_max, len(rewritten) - i), 0, -1):
                seq = tuple(t for t, _ in rewritten[i:i + n])
                if seq in self.kb.terms:
                    out.append((seq, any(d for _, d in rewritten[i:i + n])))
                    i += n
                    break
            else:
                i += 1
        return out

    def scores(self, instruction: str) -> list[TaskScore]:
        """Per-task evidence for ``instruction``, best first (candidates only: own > 0)."""
        per_task: dict[str, dict] = {}
        for term, not_tool in self._terms(instruction):
            for task_id, roles in self.kb.terms[term].items():
                s = per_task.setdefault(task_id, {"objects": set(), "weights": {}, "own": set()})
                word = " ".join(term)
                if "objects" in roles and not not_tool:
                    s["objects"].add(word)
                    s["own"].add(word)
                other = [r for r in roles if r != "objects"]
                if other:
                    s["weights"][word] = max(ROLE_WEIGHTS[r] for r in other)
                    if any(r != "contexts" for r in other):
                        s["own"].add(word)
        order = {t: i for i, t in enumerate(self.kb.task_ids)}
        out = [TaskScore(task_id=t, objects=len(s["objects"]), evidence=float(sum(s["weights"].values())),
                         own=len(s["own"]), matched=tuple(sorted(s["objects"] | set(s["weights"]))))
               for t, s in per_task.items() if s["own"]]
        return sorted(out, key=lambda s: (-s.objects, -s.evidence, order[s.task_id]))

    def parse(self, instruction: str, rgb: np.ndarray | None = None) -> TaskSpec:
        """TaskSpec for ``instruction`` (``rgb`` is ignored). UnknownInstructionError if none/ambiguous."""
        if not isinstance(instruction, str) or not instruction.strip():
            raise UnknownInstructionError(
                f"empty instruction; say what to do, e.g. 'pour some water'. {_known(self.kb)}")
        ranked = self.scores(instruction)
        if not ranked:
            raise UnknownInstructionError(
                f"instruction {instruction!r} matches no known task. {_known(self.kb)} Rephrase with "
                "the action or the tool, or add a TaskEntry (see atap.perception.knowledge_base).")
        tied = [s.task_id for s in ranked if s.key == ranked[0].key]
        if len(tied) > 1:
            raise UnknownInstructionError(
                f"instruction {instruction!r} is ambiguous between {tied}; name the tool or what it "
                f"acts on (e.g. 'cut the bread with the knife'). {_known(self.kb)}")
        return _spec(self.kb.get(ranked[0].task_id))


# ------------------------------------------------------------------------------------------------
# OpenAI-compatible chat-completions parser
# ------------------------------------------------------------------------------------------------

ENV_BASE_URL = "ATAP_LLM_BASE_URL"
ENV_MODEL = "ATAP_LLM_MODEL"
ENV_API_KEY = "ATAP_LLM_API_KEY"


def encode_png(rgb: np.ndarray) -> bytes:
    """Encode an (H, W, 3) image (uint8, or float in [0, 1]) as an 8-bit RGB PNG (stdlib only)."""
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] == 0 or a.shape[1] == 0:
        raise PerceptionError(f"rgb must be (H, W, 3), got shape {a.shape}")
    if a.dtype != np.uint8:
        a = a * 255.0 if np.issubdtype(a.dtype, np.floating) and np.nanmax(a) <= 1.0 else a
        a = np.clip(np.nan_to_num(a), 0, 255).astype(np.uint8)
    h, w, _ = a.shape
    raw = np.hstack([np.zeros((h, 1), np.uint8), a.reshape(h, w * 3)]).tobytes()  # filter 0 per row

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))


class ChatCompletionsParser:
    """Parser backed by an OpenAI-compatible ``POST {base_url}/chat/completions`` (id ``"chat"``).

    Mirrors the paper's single VLM query at episode start: a system prompt lists the knowledge
    base's (category, affordance) pairs, the user message carries the instruction and, when given,
    the initial RGB image as a base64 PNG ``image_url`` part. The JSON reply
    ``{"target_category", "affordance"}`` is validated against the knowledge base.

    base_url / model / api_key default to $ATAP_LLM_BASE_URL / $ATAP_LLM_MODEL / $ATAP_LLM_API_KEY;
    base_url and model are required (ConfigError otherwise), the key is optional (local servers).
    timeout_s: per-request timeout. max_image_side: the image is strided down to at most this.
    Errors: HTTP failures, timeouts and unparseable replies -> PerceptionError; a reply naming no
    or an unknown (category, affordance) pair -> UnknownInstructionError.
    """

    id = "chat"

    def __init__(self, base_url: str | None = None, model: str | None = None, api_key: str | None = None,
                 *, timeout_s: float = 30.0, knowledge_base: KnowledgeBase | None = None,
                 temperature: float = 0.0, max_image_side: int = 512) -> None:
        self.base_url = (base_url or os.environ.get(ENV_BASE_URL, "")).strip().rstrip("/")
        self.model = (model or os.environ.get(ENV_MODEL, "")).strip()
        self._api_key = (api_key or os.environ.get(ENV_API_KEY, "")).strip()
        missing = [env for env, v in ((ENV_BASE_URL, self.base_url), (ENV_MODEL, self.model)) if not v]
        if missing:
            raise ConfigError(
                f"chat task parser is not configured: set {' and '.join(missing)} (and {ENV_API_KEY} if the "
                "endpoint needs a key), or pass base_url=/model=/api_key=; or use the offline parser kind 'keyword'")
        if not self.base_url.startswith(("http://", "https://")):
            raise ConfigError(f"base_url must start with http:// or https://, got {self.base_url!r}")
        if not timeout_s > 0:
            raise ConfigError(f"timeout_s must be > 0, got {timeout_s}")
        self.timeout_s = float(timeout_s)
        self.temperature = float(temperature)
        self.max_image_side = int(max_image_side)
        self.kb = knowledge_base or default_knowledge_base()

    def config(self) -> dict:
        """JSON-able description (the API key is never included)."""
        return {"kind": self.id, "base_url": self.base_url, "model": self.model, "timeout_s": self.timeout_s,
                "temperature": self.temperature, "tasks": self.kb.task_ids}

    def system_prompt(self) -> str:
        """System message: the allowed (category, affordance) pairs and the reply format."""
        lines = [f'- target_category "{t.target_category}", affordance "{t.affordance}" (task_id "{t.task_id}"): '
                 f"{t.description or ', '.join(t.verbs)}" for t in self.kb.tasks]
        return ("You parse robot task instructions for task-oriented grasping. Given the instruction (and "
                "optionally an image of the scene), choose the object the robot must grasp and the part "
                "(affordance) to grasp it by, from exactly this list:\n" + "\n".join(lines) +
                '\nReply with one JSON object only: {"target_category": "...", "affordance": "...", '
                '"task_id": "..."}. If no listed task fits, reply {"target_category": null, "affordance": null}.')

    def request_body(self, instruction: str, rgb: np.ndarray | None = None) -> dict:
        """The JSON body sent to the endpoint."""
        text = f"Instruction: {instruction}"
        content: str | list = text
        if rgb is not None:
            a = np.asarray(rgb)
            step = max(1, int(np.ceil(max(a.shape[:2]) / max(self.max_image_side, 1))))
            png = base64.b64encode(encode_png(a[::step, ::step])).decode("ascii")
            content = [{"type": "text", "text": text},
                       {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{png}"}}]
        return {"model": self.model, "temperature": self.temperature,
                "response_format": {"type": "json_object"},
                "messages": [{"role": "system", "content": self.system_prompt()},
                             {"role": "user", "content": content}]}

    def _post(self, body: dict) -> bytes:
        url = f"{self.base_url}/chat/completions"
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        req = urllib.request.Request(url, data=json.dumps(body).encode("utf-8"), headers=headers, method="POST")
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                return resp.read()
        except urllib.error.HTTPError as exc:
            detail = exc.read()[:300].decode("utf-8", "replace") if exc.fp else ""
            raise PerceptionError(f"chat endpoint {url} answered HTTP {exc.code} {exc.reason}: {detail!r}; "
                                  f"check {ENV_BASE_URL}, {ENV_MODEL} and {ENV_API_KEY}") from exc
        except TimeoutError as exc:
            raise PerceptionError(f"chat endpoint {url} did not answer within {self.timeout_s:g} s; "
                                  "raise timeout_s or use the offline parser kind 'keyword'") from exc
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise PerceptionError(f"chat endpoint {url} did not answer within {self.timeout_s:g} s; "
                                      "raise timeout_s or use the offline parser kind 'keyword'") from exc
            raise PerceptionError(f"cannot reach chat endpoint {url}: {exc.reason}; check {ENV_BASE_URL}") from exc
        except OSError as exc:
            raise PerceptionError(f"request to chat endpoint {url} failed: {exc}") from exc

    @staticmethod
    def _reply_json(payload: bytes) -> dict:
        """The model's JSON answer from a chat-completions response body."""
        try:
            content = json.loads(payload)["choices"][0]["message"]["content"]
            if isinstance(content, list):  # some servers return content parts
                content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
            text = str(content).strip()
            if text.startswith("```"):
                text = text.strip("`").removeprefix("json").strip()
            answer = json.loads(text)
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise PerceptionError(f"chat endpoint returned a malformed reply ({exc}): {payload[:300]!r}; "
                                  "the model must answer with a JSON object") from exc
        if not isinstance(answer, dict):
            raise PerceptionError(f"chat reply must be a JSON object, got {answer!r}")
        return answer

    def parse(self, instruction: str, rgb: np.ndarray | None = None) -> TaskSpec:
        """Query the endpoint once and validate the answer against the knowledge base."""
        if not isinstance(instruction, str) or not instruction.strip():
            raise UnknownInstructionError(f"empty instruction; say what to do. {_known(self.kb)}")
        answer = self._reply_json(self._post(self.request_body(instruction, rgb)))
        cat, aff = answer.get("target_category"), answer.get("affordance")
        entry = self.kb.find(cat, aff) if isinstance(cat, str) and isinstance(aff, str) else None
        if entry is None:
            raise UnknownInstructionError(
                f"chat model mapped {instruction!r} to (target_category={cat!r}, affordance={aff!r}), "
                f"which is no known task. {_known(self.kb)}")
        return _spec(entry)


# ------------------------------------------------------------------------------------------------
# Registry
# ------------------------------------------------------------------------------------------------

def _embedding_parser(**kw) -> TaskParser:
    """Lazy factory of the MiniLM parser (extra ``atap[nlp]``; imports torch only when built)."""
    from atap.perception.embedding_parser import EmbeddingTaskParser

    return EmbeddingTaskParser(**kw)


TASK_PARSERS: dict[str, type] = {KnowledgeBaseParser.id: KnowledgeBaseParser,
                                 ChatCompletionsParser.id: ChatCompletionsParser,
                                 "embedding": _embedding_parser}


def make_task_parser(kind: str = "keyword", **kw) -> TaskParser:
    """Build a task parser by registry id (``"keyword"`` or ``"chat"``) with its keyword arguments."""
    cls = TASK_PARSERS.get(kind)
    if cls is None:
        raise ConfigError(f"unknown task parser {kind!r}; choose one of {sorted(TASK_PARSERS)}")
    try:
        return cls(**kw)
    except TypeError as exc:
        raise ConfigError(f"bad arguments for task parser {kind!r}: {exc}") from exc


def parse_instruction_cli(instruction: str, kind: str = "keyword", **kw) -> dict:
    """Parse for the CLI: TaskSpec as a dict plus the parser's config (JSON-able)."""
    parser = make_task_parser(kind, **kw)
    return {**parser.parse(instruction).to_dict(), "parser": parser.config()}
