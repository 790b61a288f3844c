"""Offline task knowledge base: which object and which part an instruction asks for.

This is the offline substitute for the paper's GPT-4o task parsing (Sec. IV.B): a table of
tasks, each naming the target category, the affordance (the part to grasp) and the words that
evoke it. :class:`atap.perception.task.KnowledgeBaseParser` scores instructions against it.

Each :class:`TaskEntry` lists its vocabulary by role (weights used by the parser in brackets):

* ``objects`` – nouns naming the tool itself ("mug", "scissors"). An explicit mention of a
  tool outranks any amount of verb/context evidence, unless it is a destination ("pour tea
  into the cup") or a measure ("a cup of coffee").
* ``contexts`` – what the tool acts on ("water", "bread", "paper") [2]. Contexts only
  strengthen a task that also has an object, verb or part hit; "some bread" alone selects nothing.
* ``verbs`` – the actions ("pour", "slice", "trim") [1]. Verbs shared by several tasks
  ("cut") are disambiguated by contexts or objects ("cut paper" → scissors).
* ``parts`` – names of the affordance part ("finger loop") [1].

Terms may be phrases ("finger loop"); they are written in base form and matched after the
same normalisation as the instruction (lowercase, punctuation stripped, plural / verb
inflections reduced to a vocabulary word, stop words removed). ``SYNONYMS`` rewrites aliases
("skillet" → "pan") before scoring, so an alias only has to be added once.

How to add a task
-----------------
Append a ``TaskEntry`` to ``DEFAULT_TASKS`` (keep ``task_id`` "<category>-<verb>"), or build a
knowledge base at run time without editing code::

    kb = default_knowledge_base().extended([TaskEntry(
        task_id="ladle-scoop", target_category="ladle", affordance="handle",
        objects=("ladle",), verbs=("scoop", "ladle"), contexts=("soup", "stew"))])
    parser = KnowledgeBaseParser(kb)

or load entries from YAML with :meth:`KnowledgeBase.from_yaml` (a list of mappings with the
same field names; ``extend_default: true`` at the top level keeps the built-in tasks). Then add
paraphrase tests for the new task and check that existing paraphrases still map correctly.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

from atap.errors import ConfigError

#: Vocabulary roles of a TaskEntry; one term may have several roles in a task ("screw").
ROLES = ("objects", "contexts", "verbs", "parts")


@dataclass(frozen=True)
class TaskEntry:
    """One task: grasp ``affordance`` of a ``target_category`` object, and the words evoking it."""

    task_id: str
    target_category: str
    affordance: str
    description: str = ""
    objects: tuple[str, ...] = ()
    verbs: tuple[str, ...] = ()
    contexts: tuple[str, ...] = ()
    parts: tuple[str, ...] = ()
    examples: tuple[str, ...] = field(default=(), compare=False)

    def summary(self) -> str:
        """One line for error messages and prompts: 'mug-pour (mug/handle: pour, drink, …)'."""
        words = ", ".join(list(dict.fromkeys(self.verbs + self.objects))[:4])
        return f"{self.task_id} ({self.target_category}/{self.affordance}: {words})"


DEFAULT_TASKS: tuple[TaskEntry, ...] = (
    TaskEntry(
        task_id="mug-pour", target_category="mug", affordance="handle",
        description="pour (or drink/serve) a beverage with a mug; grasp the mug handle",
        objects=("mug", "coffee mug", "tea mug"),
        verbs=("pour", "drink", "serve", "sip", "brew"),
        contexts=("water", "tea", "coffee", "milk", "juice", "cocoa", "chocolate", "beverage",
                  "liquid", "soda", "lemonade", "wine", "beer", "broth"),
        parts=("mug handle",),
        examples=("pour some water", "Pour me some WATER!", "serve coffee", "drink tea",
                  "grab the mug by its handle"),
    ),
    TaskEntry(
        task_id="knife-cut", target_category="knife", affordance="handle",
        description="cut/slice/chop food with a knife; grasp the knife handle",
        objects=("knife", "bread knife", "kitchen knife", "chef knife", "paring knife"),
        verbs=("cut", "slice", "chop", "dice", "mince", "carve", "peel", "fillet", "julienne",
               "spread", "halve", "butter"),
        contexts=("bread", "loaf", "toast", "baguette", "vegetable", "onion", "carrot", "tomato",
                  "potato", "cucumber", "pepper", "garlic", "celery", "lettuce", "apple",
                  "fruit", "banana", "orange", "lemon", "melon", "meat", "steak", "chicken",
                  "ham", "sausage", "fish", "cheese", "cake", "pie", "pizza", "sandwich",
                  "butter", "jam"),
        parts=("knife handle",),
        examples=("slice the bread", "could you slice the bread?", "chop onions",
                  "dice the carrots", "cut the cake"),
    ),
    TaskEntry(
        task_id="scissors-cut", target_category="scissors", affordance="loop",
        description="cut paper/ribbon/tape with scissors; grasp a finger loop",
        objects=("scissors",),
        verbs=("cut", "trim", "snip", "clip"),
        contexts=("paper", "ribbon", "tape", "string", "thread", "yarn", "twine", "rope",
                  "fabric", "cloth", "felt", "cardboard", "card", "hair", "label", "tag",
                  "coupon", "envelope", "wrapping", "wrapper", "sticker", "bandage", "gauze",
                  "wire", "zip tie", "package", "photo", "picture", "sheet", "page"),
        parts=("loop", "finger loop", "finger hole"),
        examples=("trim this ribbon", "cut the paper in half", "snip the thread",
                  "grab the scissors", "cut some tape"),
    ),
    TaskEntry(
        task_id="hammer-nail", target_category="hammer", affordance="handle",
        description="hammer a nail; grasp the hammer handle",
        objects=("hammer",),
        verbs=("hammer", "pound", "nail"),
        contexts=("nail", "peg", "tack", "stake"),
        parts=("hammer handle",),
        examples=("hammer a nail", "drive the nail into the board", "pound the peg"),
    ),
    TaskEntry(
        task_id="spatula-flip", target_category="spatula", affordance="handle",
        description="flip or lift food with a spatula; grasp the spatula handle",
        objects=("spatula",),
        verbs=("flip", "scrape"),
        contexts=("pancake", "burger", "patty", "omelette", "crepe", "egg", "fritter"),
        parts=("spatula handle",),
        examples=("flip the pancake", "flip the burgers", "flip the crepes over"),
    ),
    TaskEntry(
        task_id="pan-fry", target_category="pan", affordance="handle",
        description="fry or sauté food in a pan; grasp the pan handle",
        objects=("pan",),
        verbs=("fry", "saute", "sear", "scramble", "cook"),
        contexts=("egg", "bacon", "omelette", "sausage", "mushroom", "steak"),
        parts=("pan handle",),
        examples=("fry an egg", "scramble some eggs", "fry the bacon"),
    ),
    TaskEntry(
        task_id="cup-drink", target_category="cup", affordance="handle",
        description="drink from a cup (a cup must be named; bare 'drink tea' maps to the mug)",
        objects=("cup",),
        verbs=("drink", "sip"),
        contexts=(),
        parts=("cup handle",),
        examples=("drink from the cup", "take a sip from the teacup", "hand me the cup"),
    ),
    TaskEntry(
        task_id="screwdriver-turn", target_category="screwdriver", affordance="handle",
        description="tighten or loosen a screw; grasp the screwdriver handle",
        objects=("screwdriver",),
        verbs=("screw", "unscrew", "tighten", "loosen", "fasten"),
        contexts=("screw",),
        parts=("screwdriver handle",),
        examples=("tighten the screw", "unscrew the screws", "loosen this screw"),
    ),
)

#: Alias (phrase, base form) -> canonical term; applied before scoring.
SYNONYMS: dict[str, str] = {
    "teacup": "cup", "tumbler": "cup", "scissor": "scissors", "shears": "scissors",
    "skillet": "pan", "frying pan": "pan", "fry pan": "pan", "saucepan": "pan", "wok": "pan",
    "mallet": "hammer", "turner": "spatula", "flipper": "spatula", "cleaver": "knife",
    "veggie": "vegetable", "produce": "vegetable", "espresso": "coffee", "latte": "coffee",
    "cappuccino": "coffee", "americano": "coffee", "chai": "tea", "cuppa": "tea",
    "h2o": "water", "chop up": "chop", "cut up": "cut", "slice up": "slice",
}

#: Words dropped before phrase matching (they carry no task information).
STOP_WORDS = frozenset("""
a an the some any me my your our their his her its it this that these those there here
please could would can will shall should may might must you i we he she they us let lets
want wanna need like love to of for with using use by from and or then also just now
up down off out over about into onto inside in on at as is are be am was were been do does
did done go get got make made help kindly hey hi ok okay something thing bit little piece
half pieces two three both all each one
""".split())

#: After one of these, the next object noun names where something goes, not the tool.
DESTINATION_PREPOSITIONS = frozenset({"into", "onto", "inside", "in"})
#: A noun directly followed by "of" is a measure ("a cup of tea", "a mug of coffee"), not the tool.
_MEASURE_MARKER = "of"
#: Tokens that end a destination phrase.
_PHRASE_BOUNDARIES = frozenset({"and", "then", "with", "using", "by", "from", "for", ",", ";"})

#: Irregular inflections not covered by the suffix rules.
IRREGULAR = {
    "scissors": "scissors", "knives": "knife", "loaves": "loaf", "halves": "halve", "leaves": "leaf",
    "drank": "drink", "drunk": "drink", "fried": "fry", "fries": "fry", "ate": "eat", "driven": "drive",
    "drove": "drive", "struck": "strike", "cookies": "cookie", "tomatoes": "tomato",
    "potatoes": "potato", "dishes": "dish", "sandwiches": "sandwich", "peaches": "peach",
    "pancakes": "pancake", "shelves": "shelf",
}

_TOKEN_RE = re.compile(r"[a-z0-9]+(?:'[a-z]+)?|[,;]")


def _deinflections(word: str) -> list[str]:
    """Candidate base forms of ``word`` in priority order (naive English suffix rules)."""
    c: list[str] = []
    if word.endswith("ies") and len(word) > 4:
        c.append(word[:-3] + "y")
    if word.endswith("es") and len(word) > 3:
        c.append(word[:-2])
    if word.endswith("s") and not word.endswith("ss") and len(word) > 3:
        c.append(word[:-1])
    if word.endswith("ing") and len(word) > 5:
        stem = word[:-3]
        c += [stem, stem + "e"]
        if len(stem) > 2 and stem[-1] == stem[-2]:
            c.append(stem[:-1])
    if word.endswith("ied") and len(word) > 4:
        c.append(word[:-3] + "y")
    if word.endswith("ed") and len(word) > 4:
        stem = word[:-2]
        c += [stem, word[:-1]]
        if len(stem) > 2 and stem[-1] == stem[-2]:
            c.append(stem[:-1])
    return c


class KnowledgeBase:
    """An immutable set of :class:`TaskEntry` plus the normaliser built from their vocabulary.

    Raises ConfigError on duplicate task ids, duplicate (category, affordance) pairs or empty
    vocabularies.
    """

    def __init__(self, tasks: Iterable[TaskEntry], synonyms: Mapping[str, str] | None = None) -> None:
        self.tasks: tuple[TaskEntry, ...] = tuple(tasks)
        if not self.tasks:
            raise ConfigError("knowledge base has no tasks; pass at least one TaskEntry")
        ids = [t.task_id for t in self.tasks]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ConfigError(f"duplicate task_id(s) {dup} in the knowledge base; task ids must be unique")
        pairs = [(t.target_category, t.affordance) for t in self.tasks]
        dup_pairs = sorted({p for p in pairs if pairs.count(p) > 1})
        if dup_pairs:
            raise ConfigError(f"(category, affordance) pair(s) {dup_pairs} appear in several tasks; "
                              "merge those tasks' vocabularies into one entry")
        for t in self.tasks:
            if not (t.task_id and t.target_category and t.affordance):
                raise ConfigError(f"task {t!r} needs a task_id, target_category and affordance")
            if not any(getattr(t, r) for r in ROLES):
                raise ConfigError(f"task {t.task_id!r} has no objects/verbs/contexts/parts to match on")
        raw_syn = dict(SYNONYMS if synonyms is None else synonyms)
        # Base-form vocabulary: every word of every term, alias and canonical form.
        words: set[str] = set()
        for t in self.tasks:
            for r in ROLES:
                for term in getattr(t, r):
                    words.update(term.lower().split())
        for k, v in raw_syn.items():
            words.update(k.lower().split())
            words.update(v.lower().split())
        self._vocab = frozenset(words)
        self.synonyms: dict[tuple[str, ...], tuple[str, ...]] = {
            self._normalise_term(k): self._normalise_term(v) for k, v in raw_syn.items()}
        # term (normalised token tuple) -> {task_id: roles of the term in that task, ROLES order}
        self.terms: dict[tuple[str, ...], dict[str, tuple[str, ...]]] = {}
        for t in self.tasks:
            for r in ROLES:
                for term in getattr(t, r):
                    per_task = self.terms.setdefault(self._normalise_term(term), {})
                    if r not in per_task.get(t.task_id, ()):
                        per_task[t.task_id] = per_task.get(t.task_id, ()) + (r,)
        self.max_term_len = max(len(k) for k in list(self.terms) + list(self.synonyms))

    # --- construction -------------------------------------------------------------------------
    def extended(self, tasks: Iterable[TaskEntry], synonyms: Mapping[str, str] | None = None
                 ) -> "KnowledgeBase":
        """A new knowledge base with extra ``tasks`` (replacing entries with the same task_id)."""
        new = list(tasks)
        ids = {t.task_id for t in new}
        syn = {**SYNONYMS, **(synonyms or {})}
        return KnowledgeBase([t for t in self.tasks if t.task_id not in ids] + new, syn)

    @classmethod
    def from_dicts(cls, entries: Iterable[Mapping], synonyms: Mapping[str, str] | None = None,
                   extend_default: bool = False) -> "KnowledgeBase":
        """Build from JSON/YAML-like mappings with :class:`TaskEntry` field names."""
        allowed = {f.name for f in fields(TaskEntry)}
        tasks = []
        for i, e in enumerate(entries):
            if not isinstance(e, Mapping):
                raise ConfigError(f"task entry #{i} must be a mapping, got {type(e).__name__}")
            unknown = set(e) - allowed
            if unknown:
                raise ConfigError(f"task entry #{i} has unknown field(s) {sorted(unknown)}; "
                                  f"allowed: {sorted(allowed)}")
            try:
                kw = {k: (tuple(str(x) for x in v) if isinstance(v, (list, tuple))
                          else (str(v),) if k in ROLES + ("examples",) else str(v))
                      for k, v in e.items()}
                tasks.append(TaskEntry(**kw))
            except TypeError as exc:
                raise ConfigError(f"task entry #{i} is incomplete ({exc}); it needs task_id, "
                                  "target_category and affordance") from exc
        if extend_default:
            return default_knowledge_base().extended(tasks, synonyms)
        return cls(tasks, {**SYNONYMS, **(synonyms or {})})

    @classmethod
    def from_yaml(cls, path: str | Path) -> "KnowledgeBase":
        """Load ``{tasks: [...], synonyms: {...}, extend_default: bool}`` or a bare task list."""
        import yaml

        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read knowledge base YAML {path}: {exc}") from exc
        if isinstance(data, list):
            return cls.from_dicts(data)
        if not isinstance(data, Mapping) or "tasks" not in data:
            raise ConfigError(f"{path}: expected a list of tasks or a mapping with a 'tasks' key")
        return cls.from_dicts(data["tasks"], data.get("synonyms"), bool(data.get("extend_default", False)))

    # --- queries ------------------------------------------------------------------------------
    def get(self, task_id: str) -> TaskEntry:
        """The entry with ``task_id``; ConfigError listing the known ids otherwise."""
        for t in self.tasks:
            if t.task_id == task_id:
                return t
        raise ConfigError(f"unknown task_id {task_id!r}; known: {self.task_ids}")

    @property
    def task_ids(self) -> list[str]:
        return [t.task_id for t in self.tasks]

    def pairs(self) -> dict[tuple[str, str], TaskEntry]:
        """(target_category, affordance) -> entry."""
        return {(t.target_category, t.affordance): t for t in self.tasks}

    def find(self, target_category: str, affordance: str) -> TaskEntry | None:
        """Entry for a (category, affordance) pair (case/whitespace-insensitive), or None."""
        key = (str(target_category).strip().lower(), str(affordance).strip().lower())
        return self.pairs().get(key)

    def describe(self) -> str:
        """Comma-separated one-line summaries of all tasks (for error messages)."""
        return "; ".join(t.summary() for t in self.tasks)

    # --- normalisation ------------------------------------------------------------------------
    def lemma(self, word: str) -> str:
        """Base form of one lowercase token: irregular table, else the first suffix-rule candidate
        that is a vocabulary word ("slices" -> "slice", "chopped" -> "chop"), else the token."""
        if word in IRREGULAR:
            return IRREGULAR[word]
        for cand in _deinflections(word):  # before the exact form: "cutting" -> "cut", not "cutting"
            if cand in self._vocab:
                return cand
        return word

    def _normalise_term(self, term: str) -> tuple[str, ...]:
        return tuple(self.lemma(w) for w in _TOKEN_RE.findall(term.lower()) if w not in ",;")

    def tokens(self, text: str) -> list[tuple[str, bool]]:
        """Normalised content tokens of ``text`` as (lemma, not_tool) pairs.

        Lowercases, strips punctuation and possessives, lemmatises and drops stop words.
        ``not_tool`` marks tokens that cannot name the tool: up to 4 content tokens after a
        destination preposition ("pour tea into the cup", until the next boundary word) and
        measure nouns followed by "of" ("a cup of tea").
        """
        raw = [w.split("'")[0] for w in _TOKEN_RE.findall(text.lower())]
        out: list[tuple[str, bool]] = []
        dest = 0  # remaining tokens of an open destination phrase
        for i, w in enumerate(raw):
            if w in DESTINATION_PREPOSITIONS:
                dest = 4
                continue
            if w in _PHRASE_BOUNDARIES:
                dest = 0
                continue
            if w in STOP_WORDS or not w:
                continue
            measure = i + 1 < len(raw) and raw[i + 1] == _MEASURE_MARKER
            out.append((self.lemma(w), dest > 0 or measure))
            dest = max(dest - 1, 0)
        return out


def default_knowledge_base() -> KnowledgeBase:
    """The built-in knowledge base (``DEFAULT_TASKS`` with ``SYNONYMS``)."""
    return KnowledgeBase(DEFAULT_TASKS, SYNONYMS)


def resolve_knowledge_base(knowledge_base) -> "KnowledgeBase":
    """A KnowledgeBase from None (the built-in table), a YAML path, or a KnowledgeBase."""
    from pathlib import Path

    from atap.errors import ConfigError

    if knowledge_base is None:
        return default_knowledge_base()
    if isinstance(knowledge_base, (str, Path)):
        return KnowledgeBase.from_yaml(knowledge_base)
    if not isinstance(knowledge_base, KnowledgeBase):
        raise ConfigError("knowledge_base must be a KnowledgeBase or a YAML path, "
                          f"got {type(knowledge_base).__name__}")
    return knowledge_base
