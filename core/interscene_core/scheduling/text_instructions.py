"""Rule-based parser of short text instructions: "sit on chair_1, then lie on the sofa",
"walk to 2.0 1.5 and wait 3 s", "get up". Scene-aware: object references are resolved against the
scene's objects (name -> category, in scene-file order).

Grammar: clauses separated by ``,`` ``;`` ``.`` ``then`` ``and`` ``finally`` ``after that`` (a comma
between two numbers belongs to a coordinate pair); leading fillers such as "first", "next", "please"
are ignored. Each clause is one of (the first pattern of :data:`CLAUSE_PATTERNS` that matches wins):

====================  ==================================================================
sit                   "sit (down) (on|in|at) <object>", "take a seat on <object>"
lie                   "lie / lay (down) (on|in) <object>", "rest on <object>"
getup                 "get up / getup / stand up / rise (from|off) [<object>]"
walk_to               "walk / go / move / head / walk_to (to|towards) <x> <y> | <object>"
                      (an object means its approach point, the free spot in front of it)
wait                  "wait / pause / stay (for) [<seconds> (s|sec|seconds)]"
====================  ==================================================================

Object references: an exact name ("chair_1", also "chair 1"), a category ("the sofa": the unique
object of that category, an error naming the candidates when there are several), or an ordinal and
a category ("the 2nd chair", "the last stool": scene-file order). Every failure raises
:class:`~.codes.InstructionError` with a code, the clause index and a reason that quotes the text it
could not use.
"""

from __future__ import annotations

import math
import re
from typing import Callable, Mapping

from . import codes
from ..scene import ObjectInfo
from .codes import InstructionError
from .steps import Step

_SEPARATORS = re.compile(r"\s*(?:[,;]|\.(?!\d)|\bthen\b|\band\b|\bfinally\b|\bafter that\b"
                         r"|\bafterwards\b)\s*")
_COORDINATE_COMMA = re.compile(r"(-?\d+(?:\.\d*)?)\s*,\s*(?=[-+]?\.?\d)")
_FILLERS = ("first", "next", "please", "now", "lastly", "then", "and", "finally")
_ARTICLES = ("the", "a", "an", "that", "this")
_ORDINALS = {"first": 0, "1st": 0, "second": 1, "2nd": 1, "third": 2, "3rd": 2, "fourth": 3,
             "4th": 3, "fifth": 4, "5th": 4, "last": -1}
CATEGORY_SYNONYMS = {"couch": "sofa", "armchair": "chair", "seat": "chair"}
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)"
_SECONDS = r"(?:s|sec|secs|second|seconds)"


def _clauses(text: str) -> list[str]:
    text = _COORDINATE_COMMA.sub(r"\1 ", text.strip().lower().replace("(", " ").replace(")", " "))
    return [c.strip() for c in _SEPARATORS.split(text) if c and c.strip()]


def _strip_fillers(clause: str) -> str:
    words = clause.split()
    while words and words[0] in _FILLERS:
        words.pop(0)
    return " ".join(words)


class _ObjectResolver:
    """Object references -> scene object names (see module doc)."""

    def __init__(self, objects: Mapping[str, ObjectInfo]):
        self.objects = objects
        self.categories = {name: info.category for name, info in objects.items()}

    def __call__(self, ref: str, index: int) -> str:
        words = ref.split()
        while words and words[0] in _ARTICLES:
            words.pop(0)
        if not words:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, f"{ref!r}: no object named", index)
        name = "_".join(words)
        if name in self.categories:
            return name
        ordinal = _ORDINALS.get(words[0]) if len(words) > 1 else None
        category_words = words[1:] if ordinal is not None else words
        category = self._category(" ".join(category_words))
        candidates = [n for n, c in self.categories.items() if c == category]
        if not candidates:
            known = ", ".join(self.categories) or "none"
            raise InstructionError(codes.UNKNOWN_OBJECT, f"{ref!r}: no object named {name!r} and no object "
                                   f"of that category in the scene (objects: {known})", index)
        if ordinal is not None:
            if ordinal >= len(candidates):
                raise InstructionError(codes.UNKNOWN_OBJECT, f"{ref!r}: the scene has only "
                                       f"{len(candidates)} {category}(s): {', '.join(candidates)}", index)
            return candidates[ordinal]
        if len(candidates) > 1:
            raise InstructionError(codes.UNKNOWN_OBJECT, f"{ref!r} is ambiguous: {', '.join(candidates)} are "
                                   f"all {category}s; name one (e.g. {candidates[0]!r} or 'the first {category}')",
                                   index)
        return candidates[0]

    @staticmethod
    def _category(words: str) -> str:
        word = words.replace(" ", "_")
        return CATEGORY_SYNONYMS.get(word, word)


def _need_object(verb: str, index: int, clause: str) -> InstructionError:
    return InstructionError(codes.MALFORMED_INSTRUCTION, f"{clause!r}: {verb!r} needs an object "
                            f"(e.g. '{verb} on chair_1')", index)


def _sit(match, resolve, index, clause) -> Step:
    return Step("sit", target=resolve(match["obj"], index))


def _lie(match, resolve, index, clause) -> Step:
    return Step("lie", target=resolve(match["obj"] or match["obj2"], index))


def _getup(match, resolve, index, clause) -> Step:
    return Step("getup", target=resolve(match["obj"], index) if match["obj"] else None)


def _walk(match, resolve, index, clause) -> Step:
    """A point, or an object: its approach point (the free spot in front of it)."""
    rest = match["rest"].strip()
    numbers = re.fullmatch(rf"({_NUMBER})\s+({_NUMBER})", rest)
    if numbers:
        x, y = float(numbers[1]), float(numbers[2])
        return Step("walk_to", point=(x, y))
    if re.search(r"\d", rest) and re.fullmatch(rf"(?:{_NUMBER}\s*)+", rest):
        raise InstructionError(codes.MALFORMED_INSTRUCTION, f"{clause!r}: a point needs two numbers "
                               "(x y, m in the world frame)", index)
    info = resolve.objects[resolve(rest, index)]
    x, y = (float(v) for v in info.approach_point)
    return Step("walk_to", point=(x, y))


def _wait(match, resolve, index, clause) -> Step:
    seconds = float(match["num"]) if match["num"] else None
    if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
        raise InstructionError(codes.MALFORMED_INSTRUCTION, f"{clause!r}: the duration must be > 0 s", index)
    return Step("wait", duration_s=seconds)


def _missing_object(verb: str):
    def build(match, resolve, index, clause):
        raise _need_object(verb, index, clause)
    return build


def _missing_point(match, resolve, index, clause) -> Step:
    raise InstructionError(codes.MALFORMED_INSTRUCTION, f"{clause!r}: where to? give a point "
                           "(x y, m) or an object", index)


ClauseBuilder = Callable[..., Step]
CLAUSE_PATTERNS: list[tuple[re.Pattern, ClauseBuilder]] = [
    (re.compile(r"(?:get up|getup|get_up|stand up|rise)(?:\s+(?:from|off|of))*(?:\s+(?P<obj>.+))?"), _getup),
    (re.compile(r"(?:sit(?: down)?|take a seat|have a seat)(?:\s+(?:on|in|at|onto))?\s+(?P<obj>.+)"), _sit),
    (re.compile(r"(?:lie|lay)(?: down)?(?:\s+(?:on|in|onto|upon))?\s+(?P<obj>.+)|rest\s+(?:on|in)\s+(?P<obj2>.+)"),
     _lie),
    (re.compile(r"(?:walk_to|walk|go|move|head)(?:\s+(?:over|back))?(?:\s+(?:to|towards|toward))?"
                r"\s+(?P<rest>.+)"), _walk),
    (re.compile(rf"(?:wait|pause|stay|stand still)(?:\s+for)?(?:\s+(?P<num>{_NUMBER})\s*{_SECONDS}?)?"), _wait),
    (re.compile(r"sit(?: down)?|take a seat"), _missing_object("sit")),
    (re.compile(r"(?:lie|lay)(?: down)?"), _missing_object("lie")),
    (re.compile(r"(?:walk_to|walk|go)(?:\s+to)?"), _missing_point),
]
"""(full-match pattern, builder(match, resolve, clause index, clause) -> Step), tried in order."""

KNOWN_PHRASES = "sit on <object>, lie on <object>, get up [from <object>], walk to <x> <y> | <object>, wait [<s>]"


def parse_text_instruction(text: str, objects: Mapping[str, ObjectInfo]) -> list[Step]:
    """The steps of ``text`` in a scene with ``objects`` (Scene.object_infos: name -> ObjectInfo, in
    scene-file order). Raises InstructionError (code, clause index, reason)."""
    clauses = _clauses(text or "")
    if not clauses:
        raise InstructionError(codes.MALFORMED_INSTRUCTION, "empty instruction text")
    resolve = _ObjectResolver(objects)
    steps = []
    for index, raw in enumerate(clauses):
        clause = _strip_fillers(raw)
        for pattern, build in CLAUSE_PATTERNS:
            match = pattern.fullmatch(clause)
            if match:
                steps.append(build(match, resolve, index, clause))
                break
        else:
            verb = clause.split()[0] if clause else raw
            raise InstructionError(codes.UNKNOWN_ACTION, f"cannot parse {raw!r}: unknown action {verb!r} "
                                   f"(known: {KNOWN_PHRASES})", index)
    return steps
