"""Instruction parsing (Hi-RAGrasp 2.1), offline: the rule reasoner's :class:`TaskSpec`.

``parse_instruction("Pour water from the travel mug.")`` gives action ``"pour"``,
target ``"travel mug"``, grasp parts ``("body",)`` and avoid parts ``("opening", "lid")``,
from the reasoner's own knowledge (:mod:`tograsp.reasoning.knowledge`).

How a sentence is read (a shallow, rule-based reading of English, not a grammar):

* **Words by role, not by first match.** A word that is both a verb and a noun ("comb",
  "brush", "hammer", "spoon", "hand", "nail", "oil") is a verb in a verb's slot (the start
  of a clause, after "to", a modal, "please", "and", "not", "would you mind") and a noun
  elsewhere ("comb my hair" vs "with the comb"). Polite frames ("could you", "would you
  mind", "I'd like you to", "I need to") are skipped. A function word that also names an
  object ("can": a tin) is that object only where a noun stands (after "the", "my"; after
  "that" or a noun's modifiers at the end of the phrase; right after a verb: "hand me the
  can", "pick up can"), unless a modifier makes it another kind of thing ("the watering
  can", declined), and keeps its function elsewhere ("can you pass", "so I can pour").
* **Every clause counts.** The task is the first task verb of the main clauses; a
  hand-over ("pass me the mug") stays a hand-over, and the *use* a purpose clause names
  ("so I can empty it", "to clear crumbs", "in order to pour") adds its parts to keep free.
  After a generic verb ("grab the knife to cut") the purpose's task is the task, and a measure
  it takes names the task ("get a spoonful of flour" is scooping).
* **Objects by role.** Among the known objects named, the instrument ("with / using the
  hammer", "use the jug") comes first, then the direct object, then a source ("from the
  kettle", and a container the contents are said to be in: "whatever is left in the mug";
  first for pouring); destinations ("into the cup") are never the target. A
  one-word name that is the head of another object's two-word name in the knowledge is
  read as that object when the name's modifier stands in the same clause ("pour *tea* from
  the *pot*": a tea pot, the kettle; "pour the *milk* from the *box*": a carton).
* **Parts.** "by its handle" states the grasp, and then only that part is asked for (for
  hanging it says what goes on the hook); "don't touch the blade", "without touching the
  rim", "keep your fingers off the lid", "not by the head" add parts to keep free, and win
  over everything else. A tool used for a task it is not made for ("spread butter with the
  *spatula*") keeps free the part the action's part word names on it, else (an elongated
  tool) its working end: the parts other than the one it is held by.
* **Unknown words.** A verb the knowledge lacks maps to the nearest known verb only when
  their similarity reaches :attr:`ParseConfig.similarity_threshold`; otherwise what it is
  done to may tell ("run the comb through my *hair*" is combing). An unknown tool or
  object in the object's place ("with the scissors", "pick up the phone") is declined,
  with one exception: the object of a generic or hand-over verb ("pick up the *lemon*",
  "hand me the *bread*") is the one object on the table when exactly one is there and it
  was not recognised (or its label is the named word), at lower confidence, with no parts
  asked for; with several objects, or another one, it is declined. A task verb (pour, cut,
  hammer ...) never takes an unknown object.
* **Unnamed objects.** With no object named, ``objects_on_table`` decides (the one object
  there the action fits), else a verb that names its tool ("comb my hair"), else the
  tool the knowledge says the action implies ("drive a nail" -> hammer, at lower
  confidence, and only when what it is done to is a known patient of the action).

Declining is an :class:`~tograsp.core.errors.InputError` that says what was not understood.

Confidence is a product of factors, each with a fixed meaning (see ``_CONF_*`` below):
1.0 only when the verb and the object are both matched word for word and the object is one
the action is done with. :attr:`ParseConfig.min_confidence` is the floor under which a
spec must not be executed: :func:`confident_enough` is the rule the pipeline applies.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import (
    ACTIONS,
    OBJECTS,
    PART_WORDS,
    PLACES,
    VERB_SYNONYMS,
    ActionKnowledge,
    ObjectKnowledge,
    part_named,
)

__all__ = ["ParseConfig", "parse_instruction", "confident_enough", "offline_similarity", "UNKNOWN_OBJECT",
           "MAX_INSTRUCTION_CHARS"]

logger = logging.getLogger(__name__)

#: The name a caller puts in ``objects_on_table`` for an object it could not recognise.
UNKNOWN_OBJECT = "unknown"

#: Longest instruction read, in characters: a task sentence is far shorter, and reading grows with its length.
MAX_INSTRUCTION_CHARS = 2000

# ------------------------------------------------------------------------------------------ confidence
# Each factor is an ordinal level with one meaning; a spec's confidence is their product. The
# levels were set by reasoning, not fitted; ParseConfig.min_confidence was then chosen on the tune
# split of the sentence suite (see ParseConfig).
_CONF_SYNONYM = 0.9          # a listed near-synonym of a knowledge verb ("drag" for sweeping): a paraphrase
_CONF_VERB_NAMES_TOOL = 0.9  # no object named, the verb is the tool's own name ("comb my hair")
_CONF_ONE_ON_TABLE = 0.9     # no object named, the one object on the table the action fits
_CONF_FROM_PLACE = 0.9       # a generic verb read as the action its destination implies ("put it on the hook")
_CONF_FROM_MEASURE = 0.9     # a generic verb read as the action the measure it takes implies ("get a spoonful")
_CONF_UNUSUAL_TOOL = 0.8     # the named object is not one the action is done with: its parts are guessed
_CONF_FROM_PATIENT = 0.7     # unknown verb, read from what it is done to ("run the comb through my hair")
_CONF_IMPLIED_TOOL = 0.7     # no object named or seen: the tool the knowledge says the action implies
_CONF_ASSUMED_UNKNOWN = 0.7  # a generic verb's object the knowledge lacks, taken to be the one unrecognised object
_CONF_NO_VERB = 0.5          # an object but no verb at all: a plain pick
_CONF_NOT_ON_TABLE = 0.5     # the named object is not among the (all recognised) objects on the table


def offline_similarity(word: str, verb: str) -> float:
    """The offline default similarity of an instruction word and a knowledge verb, in [0, 1].

    1.0 for the same word; :data:`_CONF_SYNONYM` (0.9) when ``verb`` is listed for ``word``
    in :data:`tograsp.reasoning.knowledge.VERB_SYNONYMS` (a hand-written table of
    near-synonyms); otherwise spelling similarity: the larger of the Dice coefficient of
    the two words' character trigrams and, for words of five letters or more, one minus the
    edit distance over the longer length. It catches misspellings and inflections
    ("hamer", "pourring"), not meaning: "whisk" and "stir" are unrelated to it. Pass a
    learned similarity (MiniLM cosine) as :attr:`ParseConfig.similarity` for meaning.
    """
    if word == verb:
        return 1.0
    if verb in VERB_SYNONYMS.get(word, ()):
        return _CONF_SYNONYM
    dice = _trigram_dice(word, verb)
    # Below five letters one edit is a different word ("kick"/"pick", "fold"/"hold"): only trigrams count.
    edit = 1.0 - _edit_distance(word, verb) / max(len(word), len(verb)) if min(len(word), len(verb)) >= 5 else 0.0
    return max(dice, edit)


def _trigrams(word: str) -> set[str]:
    padded = f"#{word}#"
    return {padded[i:i + 3] for i in range(len(padded) - 2)}


def _trigram_dice(a: str, b: str) -> float:
    ta, tb = _trigrams(a), _trigrams(b)
    return 2.0 * len(ta & tb) / (len(ta) + len(tb)) if ta and tb else 0.0


def _edit_distance(a: str, b: str) -> int:
    row = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        prev, row[0] = row[0], i
        for j, cb in enumerate(b, 1):
            prev, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, prev + (ca != cb))
    return row[-1]


@dataclass(frozen=True)
class ParseConfig:
    """Settings of the offline instruction parser.

    Attributes
    ----------
    similarity : callable (str, str) -> float, or None
        Similarity in [0, 1] of an instruction word that is not a knowledge verb and a
        knowledge verb; None uses :func:`offline_similarity` (synonym table + spelling).
        A learned one (e.g. the cosine of MiniLM embeddings, built outside the reasoning
        package, which may not import :mod:`tograsp.memory`) relates words by meaning;
        it is called with single lower-case words, so cache it. Its scale differs from
        the offline default's: set ``similarity_threshold`` for it.
    similarity_threshold : float
        A word is read as the verb it is most similar to only at or above this value.
        0.75 for the offline default, chosen on the tune split of the sentence suite
        (``tograsp bench sentences --split tune``): measured 112/112 correct for every
        threshold from 0.65 to 0.9, 111/112 at 0.6 (a decline read as a verb); 0.75 sits
        inside the flat range and rejects one-letter changes of short words ("kick" vs
        "pick": 0.5) and two-letter ones of five-letter words ("break" vs "beat": 0.6).
        For MiniLM word cosines 0.55 was best on the tune split (108/112; offline: 112).
    min_confidence : float
        The confidence floor: a spec below it must not be executed (see
        :func:`confident_enough`); the pipeline declines with a record instead. 0.6,
        chosen on the tune split of the sentence suite: measured 112/112 correct for
        floors 0.55 and 0.6, 111 at 0.5 (a verbless "drink from the mug" read as a pick at
        0.5 is executed), 110 at 0.65 (two right readings at 0.63, a synonym with an
        implied tool, are stopped). It passes one guessed factor (0.7) or a synonym on
        top of one (0.63), and stops a bare object without a verb (0.5) and two stacked
        guesses (0.49).
    """

    similarity: Callable[[str, str], float] | None = None
    similarity_threshold: float = 0.75
    min_confidence: float = 0.6

    def __post_init__(self) -> None:
        if self.similarity is not None and not callable(self.similarity):
            raise ConfigError(describe("similarity", "a callable (word, verb) -> float in [0, 1], or None",
                                       type(self.similarity).__name__))
        for name in ("similarity_threshold", "min_confidence"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
                raise ConfigError(describe(name, "a number in [0, 1]", repr(value)))
            object.__setattr__(self, name, float(value))


def confident_enough(spec: TaskSpec, config: ParseConfig | None = None) -> bool:
    """Whether ``spec`` may be executed: its confidence reaches ``config.min_confidence``.

    The rule for the pipeline: a parsed spec for which this is False is not executed; the
    decision is declined with a record that carries the spec and its rationale.
    """
    if not isinstance(spec, TaskSpec):
        raise InputError(describe("spec", "a TaskSpec", type(spec).__name__))
    return spec.confidence >= (config or ParseConfig()).min_confidence


# ------------------------------------------------------------------------------------------ word classes

_PUNCT = frozenset(",.;:!?")
_DET = frozenset({"the", "a", "an", "this", "that", "these", "those", "my", "your", "its", "his", "her", "their",
                  "our", "some", "any", "each", "every", "both", "another", "few", "several", "two", "three",
                  "one", "other", "same", "whole", "more", "all"})
_OBJECT_PRONOUNS = frozenset({"it", "them", "this", "that", "one", "something", "everything"})
_INDIRECT = frozenset({"me", "us", "him"})
_SUBJECTS = frozenset({"i", "you", "we", "u", "someone", "somebody", "they", "he", "she", "it"})
_MODALS = frozenset({"can", "could", "would", "will", "should", "must", "may", "might", "shall"})
_NEGATIONS = frozenset({"not", "never", "without", "avoid", "avoiding", "nor", "no"})
_PREPS = frozenset({"with", "using", "from", "into", "onto", "in", "on", "to", "of", "by", "at", "off", "over",
                    "across", "through", "for", "around", "near", "away", "aside", "out", "up", "down", "under",
                    "inside", "beside", "next", "toward", "towards", "against", "along", "upon", "via", "within",
                    "behind", "above", "below", "about", "between", "back", "together", "apart", "underneath",
                    "beneath", "like"})
_CONJ = frozenset({"and", "or", "but", "then", "so", "because", "while", "if", "when", "as", "since", "before",
                   "after", "until", "once", "than"})
_ADVERBS = frozenset({"please", "kindly", "just", "now", "also", "gently", "carefully", "quickly", "slowly", "first",
                      "simply", "go", "ahead", "maybe", "perhaps", "quietly", "really", "again", "ok", "okay", "hey",
                      "robot", "right", "still", "very", "actually", "soon", "finally", "immediately", "thanks",
                      "thank", "well", "here", "there", "too", "even", "only", "bit", "little", "flat", "clean",
                      "tight", "firmly", "softly", "properly", "yet", "already", "hot", "cold"})
_QUESTION = frozenset({"what", "which", "where", "who", "how", "why", "whose"})
_BE = frozenset({"be", "am", "is", "are", "was", "were", "been", "being"})
# Verbs that frame another verb or an object without naming a task ("I need to", "use the", "help me").
_CONTROL = frozenset({"need", "want", "like", "love", "have", "has", "had", "got", "try", "going", "able", "use",
                      "help", "let", "make", "wish", "plan", "wanna", "gonna", "mind", "do", "does", "did", "start",
                      "begin", "ready", "supposed", "allowed", "prefer", "ought", "would", "uses", "used", "lets",
                      "needs", "wants", "trying", "helping", "please", "time", "ask", "asking", "tell"})
_FUNCTION = (_DET | _OBJECT_PRONOUNS | _INDIRECT | _SUBJECTS | _MODALS | _NEGATIONS | _PREPS | _CONJ | _ADVERBS
             | _QUESTION | _BE | {"do", "does", "did", "there", "here", "lets", "order", "whether", "than", "very"})
# A verb's slot: the token before it (adverbs and subjects skipped) is one of these.
_SLOT_BEFORE = frozenset({"and", "or", "but", "then", "so", "to", "not", "never", "lets", "because", "once", "when",
                          "while", "if", "mind", "let", "help", "do", "does", "did", "please", "go", "also"})
_GERUND_BEFORE = frozenset({"without", "before", "after", "while", "by", "for", "when", "from", "avoid", "avoiding",
                            "keep", "stop", "mind", "start"})
_PARTICLES = frozenset({"up", "out", "down", "over", "away", "back", "in", "off", "aside", "around"})
_INSTRUMENT = frozenset({"with", "using", "via"})
_SOURCE = frozenset({"from"})
#: Words before "in" that say where the contents are, not where they go: "whatever is left in the mug" is its source.
_STATIVE = frozenset({"left", "remaining", "is", "are", "was", "were", "sits", "sitting", "stays", "still", "kept"})
_CONTAINED_IN = frozenset({"in", "inside", "within"})
_DESTINATION = frozenset({"into", "onto", "in", "on", "to", "inside", "over", "beside", "next", "near", "under",
                          "toward", "towards", "against", "upon", "above", "behind", "across", "around", "along",
                          "underneath", "beneath", "through", "at"})
#: A measure of what an action takes, as the object of a generic verb: "get a spoonful of flour" is scooping.
_MEASURES = {"spoonful": "scoop", "spoonfuls": "scoop", "scoopful": "scoop", "ladleful": "scoop"}
_QUANTIFIERS = frozenset({"one", "some", "piece", "bit", "all", "each", "either", "any", "both", "cup", "glass",
                          "bunch", "couple", "lot", "few", "handful", "slice", *_MEASURES})
_HOLD = frozenset({"hold", "grab", "grasp", "take", "grip", "pick", "lift", "seize", "clutch", "carry", "get"})
_CLAUSE_END = _PUNCT | {"and", "but", "then", "so", "because", "while"}
_KEEP = frozenset({"keep", "keeping", "stay", "staying", "leave", "leaving"})
_KEEP_ALONE = frozenset({"mind", "careful"})  # "mind the spout", "careful with the blade"
_FREE = frozenset({"off", "away", "clear", "free", "clean", "uncovered", "open", "untouched", "alone", "dry",
                   "unblocked", "empty"})
_GENERAL_NOUNS = frozenset({"thing", "object", "item", "stuff", "something", "anything", "whatever"})  # name no kind
_TRANSFER_GET = frozenset({"get", "fetch", "bring", "grab"})  # "<verb> me the X" is a hand-over

RoleName = Literal["instrument", "direct", "source", "destination", "other"]
# Which role names the grasped object first: pouring takes the container poured from.
_ROLE_ORDER: dict[str, tuple[str, ...]] = {"pour": ("source", "instrument", "direct", "other"),
                                           "*": ("instrument", "direct", "source", "other")}

_CONTRACTIONS = ((r"\bcan't\b", "can not"), (r"\bwon't\b", "will not"), (r"\bcannot\b", "can not"),
                 (r"n't\b", " not"), (r"\blet's\b", "let us"), (r"\b(it|that|what|there|here|he|she)'s\b", r"\1 is"),
                 (r"'d\b", " would"), (r"'m\b", " am"), (r"'re\b", " are"), (r"'ll\b", " will"),
                 (r"'ve\b", " have"), (r"'s\b", ""), (r"s'(?=\s|$)", "s"))


def _tokens(text: str) -> list[str]:
    lowered = text.lower().replace("\u2019", "'").replace("`", "'")
    for pattern, replacement in _CONTRACTIONS:
        lowered = re.sub(pattern, replacement, lowered)
    return re.findall(r"[a-z]+|[,.;:!?]", lowered)


#: Words that are a function word in one sense and name a known object in another: word -> the knowledge's
#: name for that object. The knowledge leaves them out of its names (it would read the modal in "can you ..."
#: as an object); the parser reads them as the object only where a noun stands (:func:`_noun_senses`).
_NOUN_SENSES: dict[str, str] = {"can": "tin", "cans": "tins"}
#: Modifiers that make such a noun another kind of thing, which the knowledge lacks: a watering can, a trash can.
_OTHER_CANS = frozenset({"watering", "trash", "garbage", "rubbish", "waste", "jerry"})
_OTHER_KINDS: dict[str, frozenset[str]] = {"can": _OTHER_CANS, "cans": _OTHER_CANS}
# Determiners after which a word is a noun whatever follows ("the can", "my can so I can pour").
_ARTICLES = frozenset({"the", "a", "an", "my", "your", "his", "her", "its", "our", "their", "another", "each",
                       "every"})
# What may follow a noun that ends its phrase ("that can.", "the soda can on the left", "this can is empty").
_PHRASE_END = _PUNCT | _PREPS | _CONJ | _BE | {"please", "too", "now", "again"}


def _noun_senses(tokens: list[str]) -> tuple[list[str], tuple[str, ...]]:
    """``tokens`` with each word of :data:`_NOUN_SENSES` that stands where a noun stands replaced by the object's
    name, and a note per replacement.

    A noun's place: after an article or a possessive ("the can", "my can"); after another determiner, or after
    the modifiers of a noun phrase ("that can", "the soda can"), when nothing but the end of the phrase follows;
    and right after a verb, past an indirect object and a particle ("hand me can", "pick up cans") unless a
    subject follows ("tell me, can you ..."). Anywhere else the word keeps its function ("can you pass me the
    mug", "so I can pour").
    """
    out = list(tokens)
    notes = []
    for i, word in enumerate(tokens):
        name = _NOUN_SENSES.get(word)
        if name is None or i == 0 or tokens[i - 1] in _OTHER_KINDS.get(word, frozenset()):
            continue
        after = tokens[i + 1] if i + 1 < len(tokens) else "."
        phrase_ends = after in _PHRASE_END
        j = i - 1
        while j >= 0 and (tokens[j] in _INDIRECT or tokens[j] in _PARTICLES):
            j -= 1
        before = tokens[i - 1]
        k = i - 1
        while k >= 0 and tokens[k] not in _FUNCTION and tokens[k] not in _PUNCT and i - k <= 3:
            k -= 1  # back over the modifiers of a noun phrase ("the soda can")
        noun = (before in _ARTICLES
                or (before in _DET and phrase_ends)
                or (k < i - 1 and k >= 0 and tokens[k] in _DET and phrase_ends)
                or (j >= 0 and tokens[j] not in _FUNCTION and tokens[j] not in _PUNCT
                    and not _is_in(tokens[j], _CONTROL) and _slot(tokens, j) and after not in _SUBJECTS))
        if noun:
            out[i] = name
            notes.append(f"'{word}' read as a noun, the {_lemmas(name)[-1]}")
    return out, tuple(notes)


def _lemmas(word: str) -> tuple[str, ...]:
    """The word and the base forms it may be an inflection of ("cutting" -> "cut", "emptied" -> "empty")."""
    out = [word]
    if word.endswith("ing") and len(word) > 4:
        stem = word[:-3]
        out += [stem, stem + "e"]
        if len(stem) > 2 and stem[-1] == stem[-2]:
            out.append(stem[:-1])
    elif word.endswith("ied") and len(word) > 4:
        out.append(word[:-3] + "y")
    elif word.endswith("ed") and len(word) > 3:
        stem = word[:-2]
        out += [stem, word[:-1]]
        if len(stem) > 2 and stem[-1] == stem[-2]:
            out.append(stem[:-1])
    elif word.endswith("ies") and len(word) > 4:
        out.append(word[:-3] + "y")
    elif word.endswith("ves") and len(word) > 4:
        out += [word[:-3] + "fe", word[:-3] + "f"]
    elif word.endswith("es") and len(word) > 3:
        out += [word[:-2], word[:-1]]
    elif word.endswith("s") and not word.endswith("ss") and len(word) > 2:
        out.append(word[:-1])
    return tuple(dict.fromkeys(out))


def _object_forms() -> dict[tuple[str, ...], ObjectKnowledge]:
    forms: dict[tuple[str, ...], ObjectKnowledge] = {}
    for obj in OBJECTS.values():
        for name in (obj.name, *obj.aliases):
            tokens = tuple(name.split())
            last = tokens[-1]
            plurals = {last, last + "s", last + "es"}
            if last.endswith("fe"):
                plurals.add(last[:-2] + "ves")
            for form in plurals:
                forms.setdefault(tokens[:-1] + (form,), obj)
    return forms


_OBJECT_FORMS = _object_forms()


def _compound_names() -> dict[str, tuple[tuple[str, ObjectKnowledge], ...]]:
    """Head word -> (modifier, object) for every two-word name whose head alone names another object.

    From the knowledge's own names: "tea pot" (a kettle) and "pot" (a cooking pot), "milk box" (a carton) and
    "box", "vacuum jug" (a thermos) and "jug" (a kettle).
    """
    found: dict[str, list[tuple[str, ObjectKnowledge]]] = {}
    for obj in OBJECTS.values():
        for name in (obj.name, *obj.aliases):
            words = name.split()
            if len(words) != 2:
                continue
            modifier, head = words
            for form, other in _OBJECT_FORMS.items():
                if len(form) == 1 and other is not obj and form[0] in {head, head + "s", head + "es"}:
                    found.setdefault(form[0], []).append((modifier, obj))
    return {head: tuple(rows) for head, rows in found.items()}


_COMPOUNDS = _compound_names()
_OBJECT_WORDS = frozenset(w for form in _OBJECT_FORMS for w in form)
_PART_WORDS = frozenset(PART_WORDS) | {w for o in OBJECTS.values() for w in (*o.part_words, *o.part_cues)}
_PATIENTS = {p: tuple(a.action for a in ACTIONS.values() if p in a.patients)
             for p in {p for a in ACTIONS.values() for p in a.patients}}
_EXACT = {verb: tuple(a.action for a in ACTIONS.values() if verb in a.verbs)
          for verb in {v for a in ACTIONS.values() for v in a.verbs}}


def _is_in(word: str, words: frozenset[str] | set[str] | dict[str, object]) -> bool:
    return any(form in words for form in _lemmas(word))


def _patient_actions(word: str) -> tuple[str, ...]:
    for form in _lemmas(word):
        if form in _PATIENTS:
            return _PATIENTS[form]
    return ()


def _nounish(word: str) -> bool:
    """A word the knowledge knows as a thing: an object, part, patient or place."""
    return (word in _OBJECT_WORDS or _is_in(word, _PART_WORDS) or bool(_patient_actions(word))
            or _is_in(word, PLACES))


# ------------------------------------------------------------------------------------------ analysis


@dataclass(frozen=True)
class _Verb:
    index: int
    word: str
    scores: dict[str, float]  # action -> similarity at or above the threshold
    purpose: bool
    negated: bool


@dataclass(frozen=True)
class _Chunk:
    """A noun phrase: tokens [start, end), its head word, the object it names (if any) and its role."""

    start: int
    end: int
    head: str
    obj: ObjectKnowledge | None
    part_word: str | None
    role: str
    governor: int | None  # the verb (token index) whose object it is, for role "direct"
    pronoun: bool = False


@dataclass
class _Reading:
    tokens: list[str]
    kinds: list[str] = field(default_factory=list)  # "punct", "func", "verb", "control", "unknown", "content"
    verbs: list[_Verb] = field(default_factory=list)
    chunks: list[_Chunk] = field(default_factory=list)
    transfer_at: int | None = None  # a "get me" / "can I have" frame
    notes: list[str] = field(default_factory=list)  # how words were read, for the rationale


def _slot(tokens: list[str], i: int) -> bool:
    """Whether token ``i`` stands where an imperative or infinitive verb stands."""
    j = i - 1
    while j >= 0 and (tokens[j] in _ADVERBS or tokens[j] in _SUBJECTS
                      or (tokens[j] in _INDIRECT and j >= 1 and tokens[j - 1] in {"let", "help", "make"})):
        j -= 1
    if j < 0:
        return True
    before = tokens[j]
    if before in _PUNCT or before in _SLOT_BEFORE or before in _MODALS:
        return True
    return tokens[i].endswith("ing") and before in _GERUND_BEFORE


def _strong_slot(tokens: list[str], i: int) -> bool:
    """Right after "not", "to" or a modal: a verb even when the word is also an object's name ("don't block")."""
    return i > 0 and (tokens[i - 1] in {"not", "never", "to"} or tokens[i - 1] in _MODALS)


def _marker(tokens: list[str], i: int) -> tuple[bool, bool]:
    """(purpose, negated) of the verb at ``i``: what stands before it in its clause."""
    j = i - 1
    negated = False
    while j >= 0 and (tokens[j] in _ADVERBS or tokens[j] in _SUBJECTS or tokens[j] in _MODALS
                      or tokens[j] in {"do", "does", "did", "not", "never"}):
        negated = negated or tokens[j] in {"not", "never"}
        j -= 1
    if j < 0:
        return False, negated
    before = tokens[j]
    if before == "without" and tokens[i].endswith("ing"):
        return False, True
    if before in {"so", "that", "because"}:
        return True, negated
    if before in {"for", "by"} and tokens[i].endswith("ing"):
        return True, negated
    if before == "to":
        k = j - 1
        if k >= 0 and tokens[k] == "order":
            return True, negated
        if k >= 0 and (tokens[k] in _SUBJECTS or tokens[k] in _INDIRECT or tokens[k] in {"them", "her"}):
            k -= 1
        if k >= 0 and _is_in(tokens[k], _CONTROL):
            return False, negated  # "I need to drive", "I'd like you to empty": the complement is the task
        return True, negated
    return False, negated


def _scores(word: str, cfg: ParseConfig, in_slot: bool) -> dict[str, float]:
    """Action -> similarity for ``word``: exact knowledge verbs anywhere, near ones only in a verb's slot."""
    scores: dict[str, float] = {}
    for form in _lemmas(word):
        for name in _EXACT.get(form, ()):
            scores[name] = 1.0
    if not in_slot:
        return scores
    similarity = cfg.similarity or offline_similarity
    for action in ACTIONS.values():
        if action.action in scores:
            continue
        best = 0.0
        for form in _lemmas(word):
            for verb in action.verbs:
                value = float(similarity(form, verb))
                if not math.isfinite(value):
                    raise InputError(describe("ParseConfig.similarity", "a finite number in [0, 1]", value))
                best = max(best, value)
        if best >= cfg.similarity_threshold:
            scores[action.action] = min(best, 1.0)
    return scores


def _classify(tokens: list[str], cfg: ParseConfig) -> _Reading:
    tokens, noun_notes = _noun_senses(tokens)
    reading = _Reading(tokens, notes=list(noun_notes))
    for i, word in enumerate(tokens):
        if word in _PUNCT:
            reading.kinds.append("punct")
            continue
        in_slot = _slot(tokens, i)
        # "that"/"this"/"one" also stand alone ("pass me that"), so they do not make the next word a noun
        after_det = i > 0 and tokens[i - 1] in _DET and tokens[i - 1] not in {"that", "this", "one"}
        next_word = tokens[i + 1] if i + 1 < len(tokens) else ""
        if in_slot and word in _TRANSFER_GET and next_word in {"me", "us"}:
            reading.kinds.append("verb")  # "get me the cup", "bring us the kettle"
            purpose, negated = _marker(tokens, i)
            reading.verbs.append(_Verb(i, word, {"hand over": 1.0}, purpose, negated))
            continue
        if in_slot and word == "have" and i > 0 and tokens[i - 1] in {"i", "we", "me"} and next_word != "to":
            reading.kinds.append("verb")  # "can I have the mug", "let me have it"
            purpose, negated = _marker(tokens, i)
            reading.verbs.append(_Verb(i, word, {"hand over": 1.0}, purpose, negated))
            continue
        if word in _FUNCTION and not (in_slot and word in _EXACT):
            reading.kinds.append("func")
            continue
        if after_det:
            reading.kinds.append("content")
            continue
        if in_slot and _is_in(word, _CONTROL):
            reading.kinds.append("control")
            continue
        if in_slot:
            scores = _scores(word, cfg, True)
            if scores:
                purpose, negated = _marker(tokens, i)
                reading.kinds.append("verb")
                reading.verbs.append(_Verb(i, word, scores, purpose, negated))
            elif _nounish(word) and not _strong_slot(tokens, i):
                reading.kinds.append("content")
            else:
                reading.kinds.append("unknown")
            continue
        scores = _scores(word, cfg, False)
        before = tokens[i - 1] if i > 0 else ""
        if scores and not _nounish(word) and before not in _PREPS:
            purpose, negated = _marker(tokens, i)
            reading.kinds.append("verb")
            reading.verbs.append(_Verb(i, word, scores, purpose, negated))
        else:
            reading.kinds.append("content")
    reading.chunks = _by_context(reading, _chunks(reading))
    return reading


def _role(reading: _Reading, start: int) -> tuple[str, int | None]:
    """The role of the noun phrase starting at ``start``, from what governs it."""
    tokens, kinds = reading.tokens, reading.kinds
    j = start - 1
    while j >= 0:
        word = tokens[j]
        if word in _INDIRECT or (word in _PARTICLES and j > 0 and kinds[j - 1] in {"verb", "control", "unknown"}):
            j -= 1  # "hand me the mug", "pick up the box"
            continue
        if word == "of":
            if j >= 1 and tokens[j - 1] == "out":
                return "source", None
            k = j - 1
            while k >= 0 and tokens[k] in _DET:
                k -= 1
            if k >= 0 and (tokens[k] in _QUANTIFIERS or _is_in(tokens[k], _PART_WORDS)):
                j = k - 1
                while j >= 0 and (tokens[j] in _DET or kinds[j] == "content"):
                    j -= 1  # "with the head of the hammer": the role of "the head"
                continue
            return "other", None
        break
    if j < 0:
        return "other", None
    word, kind = tokens[j], kinds[j]
    if word in _INSTRUMENT or _is_in(word, {"use"}):
        return "instrument", None
    if word in _SOURCE or (word in _CONTAINED_IN and j >= 1 and tokens[j - 1] in _STATIVE):
        return "source", None
    if word in _DESTINATION:
        return "destination", None
    if kind in {"verb", "control", "unknown"}:
        return "direct", j
    return "other", None


def _chunks(reading: _Reading) -> list[_Chunk]:
    tokens, kinds = reading.tokens, reading.kinds
    chunks: list[_Chunk] = []
    i = 0
    while i < len(tokens):
        starts = tokens[i] in _DET or kinds[i] == "content"
        if tokens[i] in _OBJECT_PRONOUNS and (i + 1 >= len(tokens) or kinds[i + 1] != "content"):
            role, governor = _role(reading, i)
            chunks.append(_Chunk(i, i + 1, tokens[i], None, None, role, governor, pronoun=True))
            i += 1
            continue
        if not starts:
            i += 1
            continue
        end = i + 1 if tokens[i] in _DET else i
        while end < len(tokens) and (tokens[end] in _DET or kinds[end] == "content"):
            end += 1
        if end == i + 1 and tokens[i] in _DET:
            i += 1
            continue
        words = tokens[i:end]
        content = [w for w in words if w not in _DET]
        role, governor = _role(reading, i)
        if not content:  # determiners only ("the other one", "the same"): it stands for an object, like "it"
            chunks.append(_Chunk(i, end, words[-1], None, None, role, governor, pronoun=True))
            i = end
            continue
        obj, part_word = _name_in(content)
        chunks.append(_Chunk(i, end, content[-1], obj, part_word, role, governor))
        i = end
    return chunks


def _name_in(content: list[str]) -> tuple[ObjectKnowledge | None, str | None]:
    """The object a noun phrase names, and the part word it ends in ("the hammer's head")."""
    part_word = content[-1] if _is_in(content[-1], _PART_WORDS) else None
    body = content[:-1] if part_word is not None and len(content) > 1 else content
    if part_word is not None and len(content) == 1:
        body = []
    for size in range(min(3, len(body)), 0, -1):
        obj = _OBJECT_FORMS.get(tuple(body[-size:]))
        if obj is not None:
            return obj, part_word
    if part_word is not None and len(content) == 1:
        obj = _OBJECT_FORMS.get((content[0],))  # "blade" is a part of a knife and also names it
        if obj is not None and part_named(obj.name, content[0]) is None:
            return obj, None
    return None, part_word


def _by_context(reading: _Reading, chunks: list[_Chunk]) -> list[_Chunk]:
    """Chunks whose one-word object name is the head of another object's two-word name, re-read as that object
    when the name's modifier stands elsewhere in the same clause ("pour *tea* from the *pot*": a tea pot, which
    the knowledge calls a kettle). The modifier must not be inside an object's name itself; a note says so."""
    tokens = reading.tokens
    in_object = {i for c in chunks if c.obj is not None for i in range(c.start, c.end)}
    clauses: dict[tuple[int, int], set[str]] = {}
    out = []
    for chunk in chunks:
        content = [w for w in tokens[chunk.start:chunk.end] if w not in _DET]
        body = content[:-1] if chunk.part_word is not None and len(content) > 1 else content
        rows = _COMPOUNDS.get(body[-1], ()) if chunk.obj is not None and body else ()
        if rows and (len(body) < 2 or tuple(body[-2:]) not in _OBJECT_FORMS) \
                and _OBJECT_FORMS.get((body[-1],)) is chunk.obj:
            lo = chunk.start
            while lo > 0 and tokens[lo - 1] not in _CLAUSE_END:
                lo -= 1
            hi = chunk.end
            while hi < len(tokens) and tokens[hi] not in _CLAUSE_END:
                hi += 1
            if (lo, hi) not in clauses:  # once per clause: a long clause of many objects stays linear
                clauses[(lo, hi)] = {form for i in range(lo, hi) if i not in in_object for form in _lemmas(tokens[i])}
            clause = clauses[(lo, hi)]
            matches = {obj.name: (modifier, obj) for modifier, obj in rows if modifier in clause}
            if len(matches) == 1:
                modifier, other = next(iter(matches.values()))
                reading.notes.append(f"'{body[-1]}' with '{modifier}' read as a {modifier} {body[-1]}: "
                                     f"the {other.name}")
                chunk = replace(chunk, obj=other)
        out.append(chunk)
    return out


# ------------------------------------------------------------------------------------------ decisions


def _decline(instruction: str, what: str, fix: str) -> InputError:
    return InputError(describe("instruction", what, repr(instruction), fix))


def _unknown_objects_error(instruction: str, words: Sequence[str]) -> InputError:
    named = ", ".join(repr(w) for w in words)
    return _decline(instruction, f"a sentence naming one of the known objects {sorted(OBJECTS)}",
                    f"Not understood: the object {named}. Name a known object, or configure a VLM reasoner "
                    "for other objects.")


@dataclass(frozen=True)
class _ActionChoice:
    action: ActionKnowledge
    confidence: float
    verb: _Verb | None
    extras: tuple[ActionKnowledge, ...]
    notes: tuple[str, ...]


def _sense(verb: _Verb, reading: _Reading, named: set[str]) -> tuple[str, float]:
    """The action of a verb with several candidate senses: the one fitting a named object, then its patients."""
    candidates = sorted(verb.scores.items(), key=lambda kv: -kv[1])
    if len(candidates) > 1 and named:
        fitting = [(a, s) for a, s in candidates if any(ACTIONS[a].fits(n) for n in named)]
        candidates = fitting or candidates
    if len(candidates) > 1:
        patients = {a for w in _clause_words(reading, verb.index) for a in _patient_actions(w)}
        by_patient = [(a, s) for a, s in candidates if a in patients]
        candidates = by_patient or candidates
    return candidates[0]


def _clause_words(reading: _Reading, index: int) -> list[str]:
    """Words from ``index`` to the end of its clause."""
    words = []
    for word in reading.tokens[index + 1:]:
        if word in _PUNCT or word in {"and", "but", "then", "so", "because"}:
            break
        words.append(word)
    return words


def _from_patient(reading: _Reading, index: int) -> str | None:
    """The one action that what follows an unknown verb (in its clause) is a patient of, or None.

    Words inside the name of a known object are not patients ("pan" in "the frying pan").
    """
    in_object = {i for c in reading.chunks if c.obj is not None for i in range(c.start, c.end)}
    words = _clause_words(reading, index)
    positions = range(index + 1, index + 1 + len(words))
    actions = {a for i, w in zip(positions, words, strict=True) if i not in in_object for a in _patient_actions(w)}
    return actions.pop() if len(actions) == 1 else None


def _choose_action(instruction: str, reading: _Reading, named: set[str]) -> _ActionChoice:
    chosen: list[tuple[_Verb, ActionKnowledge, float]] = []
    for verb in reading.verbs:
        if verb.negated:
            continue
        sense, score = _sense(verb, reading, named)
        chosen.append((verb, ACTIONS[sense], score))
    unknown = [i for i, kind in enumerate(reading.kinds) if kind == "unknown"]
    framing = [i for i, kind in enumerate(reading.kinds) if kind == "control" and _is_in(reading.tokens[i], {"use"})]
    if not any(c[1].role != "generic" for c in chosen):  # no known task: unknown verbs read from their patients
        for i in sorted(unknown + framing):
            if i > 0 and reading.tokens[i - 1] in {"not", "never", "without"}:
                continue
            inferred = _from_patient(reading, i)
            if inferred is not None:
                in_purpose, negated = _marker(reading.tokens, i)
                if not negated:
                    verb = _Verb(i, reading.tokens[i], {inferred: _CONF_FROM_PATIENT}, in_purpose, False)
                    chosen.append((verb, ACTIONS[inferred], _CONF_FROM_PATIENT))
    chosen.sort(key=lambda c: c[0].index)
    main = [c for c in chosen if not c[0].purpose]
    purpose = [c for c in chosen if c[0].purpose]

    def first(rows: list[tuple[_Verb, ActionKnowledge, float]],
              roles: set[str]) -> tuple[_Verb, ActionKnowledge, float] | None:
        return next((c for c in rows if c[1].role in roles), None)

    pick = first(main, {"task", "transfer"}) or first(purpose, {"task", "transfer"})
    notes: list[str] = []
    if pick is not None:
        verb, action, score = pick
        names = dict.fromkeys(c[1].action for c in chosen if c[1].role == "task" and c[1] is not action
                              and c[0].index > verb.index)
        extras = tuple(ACTIONS[name] for name in names)
        if score < 1.0:
            notes.append(f"'{verb.word}' read as '{action.action}' (similarity {score:.2f})")
        return _ActionChoice(action, score, verb, extras, tuple(notes))
    generic = first(main + purpose, {"generic"})
    if generic is not None:
        verb, action, score = generic
        for i in range(verb.index + 1, len(reading.tokens)):  # "get a spoonful of flour": the measure says scooping
            if reading.tokens[i] in _CLAUSE_END:
                break
            measured = _MEASURES.get(reading.tokens[i])
            if measured is not None:
                return _ActionChoice(ACTIONS[measured], _CONF_FROM_MEASURE * score, verb, (),
                                     (f"'{verb.word} a {reading.tokens[i]}' read as '{measured}'",))
        for chunk in reading.chunks:  # "put the mug on the hook": the destination says hanging
            if chunk.role == "destination":
                for other in ACTIONS.values():
                    if other.places and _is_in(chunk.head, set(other.places)):
                        return _ActionChoice(other, _CONF_FROM_PLACE * score, verb, (),
                                             (f"'{verb.word} ... on the {chunk.head}' read as '{other.action}'",))
        return _ActionChoice(action, score, verb, (), ())
    if unknown:
        words = [reading.tokens[i] for i in unknown]
        raise _decline(instruction, f"a sentence whose verb is one of the known actions {sorted(ACTIONS)}",
                       f"Not understood: the verb {', '.join(repr(w) for w in words)}. Rephrase with a known "
                       "verb, or configure a VLM reasoner for other tasks.")
    return _ActionChoice(ACTIONS["pick"], _CONF_NO_VERB, None, (), ("no verb: a plain pick",))


def _table_kinds(objects_on_table: Sequence[str] | None) -> tuple[str, ...] | None:
    """Canonical object names (or :data:`UNKNOWN_OBJECT`) of what the caller says is on the table."""
    if objects_on_table is None:
        return None
    if isinstance(objects_on_table, str) or not isinstance(objects_on_table, Sequence):
        raise InputError(describe("objects_on_table", "a sequence of object names (not one string), or None",
                                  repr(objects_on_table), "Write objects_on_table=('mug',) for a single object."))
    kinds = []
    for i, name in enumerate(objects_on_table):
        if not isinstance(name, str) or not name.strip():
            raise InputError(describe(f"objects_on_table[{i}]", "a non-empty object name", repr(name),
                                      f"Use {UNKNOWN_OBJECT!r} for an object that was not recognised."))
        words = tuple(_NOUN_SENSES.get(w, w) for w in re.findall(r"[a-z]+", name.lower()))  # a label is a noun
        obj = _OBJECT_FORMS.get(words)
        kinds.append(obj.name if obj is not None else (UNKNOWN_OBJECT if words in {(UNKNOWN_OBJECT,), ("object",)}
                                                       else " ".join(words)))
    return tuple(kinds)


def _implied(instruction: str, reading: _Reading, choice: _ActionChoice) -> tuple[ObjectKnowledge, float, str]:
    """The tool of an action named by no word: the verb's own name, else the knowledge's implied tool."""
    action, verb = choice.action, choice.verb
    if verb is not None:
        for form in _lemmas(verb.word):
            obj = _OBJECT_FORMS.get((form,))
            if obj is not None and action.fits(obj.name):
                return obj, _CONF_VERB_NAMES_TOOL, f"the verb '{verb.word}' names the tool"
    if action.implied_tool is None:
        raise _decline(instruction, f"a sentence naming the object to {action.action} (one of {sorted(OBJECTS)})",
                       f"Not understood: which object; '{action.action}' can be done with "
                       f"{list(action.tools) or 'any object'}. Name it, or pass objects_on_table.")
    if verb is not None:
        after = [c for c in reading.chunks if c.role == "direct" and c.governor == verb.index]
        if after and not after[0].pronoun and action.action not in _patient_actions(after[0].head):
            raise _decline(instruction, f"a sentence naming the tool, or something one can {action.action}",
                           f"Not understood: '{after[0].head}' (not a known object, nor something the reasoner "
                           f"knows to {action.action}). Name the tool.")
    return OBJECTS[action.implied_tool], _CONF_IMPLIED_TOOL, f"no object named: '{action.action}' implies the " \
                                                             f"{action.implied_tool}"


def _choose_object(instruction: str, reading: _Reading, choice: _ActionChoice,
                   table: tuple[str, ...] | None) -> tuple[ObjectKnowledge | str, float, str]:
    """The object to grasp, its confidence factor and a note; a string names an object the knowledge lacks."""
    action = choice.action
    order = _ROLE_ORDER.get(action.action, _ROLE_ORDER["*"])
    rank = {role: i for i, role in enumerate(order)}
    named = [c for c in reading.chunks if c.obj is not None and c.role in rank]
    # an unknown noun where the grasped object would be: a tool, a source to pour from, the object of a
    # hand-over, pick or hang (the direct object of a task verb is what it is done to, not the tool)
    bearing = {"instrument"} | ({"source"} if action.action == "pour" else set()) | (
        {"direct"} if action.role != "task" or action.action == "hang" else set())
    unknown = [c for c in reading.chunks if c.obj is None and not c.pronoun and c.role in bearing
               and not _nounish(c.head) and c.head not in _FUNCTION]
    if named:
        best = min(named, key=lambda c: (rank[c.role], c.start))
        if unknown and min(rank[c.role] for c in unknown) < rank[best.role]:
            raise _unknown_objects_error(instruction, [c.head for c in unknown])
        obj, confidence, notes = best.obj, 1.0, []
        assert obj is not None
        if not action.fits(obj.name):
            confidence *= _CONF_UNUSUAL_TOOL
            notes.append(f"one does not usually {action.action} with a {obj.name}: its parts are guessed")
        if table is not None and UNKNOWN_OBJECT not in table and obj.name not in table:
            confidence *= _CONF_NOT_ON_TABLE
            notes.append(f"the {obj.name} is not among the objects on the table {list(table)}")
        return obj, confidence, "; ".join(notes)
    if any(c.role == "instrument" for c in unknown):  # "pick up the lemon with the tongs": an unknown tool
        raise _unknown_objects_error(instruction, [c.head for c in unknown])
    things = _named_things(reading, choice)
    if things:
        return _assumed_object(instruction, reading, things[0], table)
    if unknown:
        raise _unknown_objects_error(instruction, [c.head for c in unknown])
    if table is not None:
        known = sorted({k for k in table if k in OBJECTS and action.fits(k)})
        if len(known) == 1:
            return OBJECTS[known[0]], _CONF_ONE_ON_TABLE, f"no object named: the {known[0]} on the table"
        if len(known) > 1:
            raise _decline(instruction, f"a sentence naming which object to {action.action}",
                           f"Not understood: which of {known} on the table. Name the object.")
        if UNKNOWN_OBJECT not in table:
            raise _decline(instruction, f"an object on the table that one can {action.action} with",
                           f"Not understood: none of the objects on the table {list(table)} fits "
                           f"'{action.action}'. Name the object.")
    if not (choice.verb is None and action.action == "pick"):
        return _implied(instruction, reading, choice)
    raise _unknown_objects_error(instruction, [c.head for c in reading.chunks if not c.pronoun] or ["(none)"])


def _named_things(reading: _Reading, choice: _ActionChoice) -> list[_Chunk]:
    """What a generic or hand-over verb is done to when it is no known object: the nouns of its direct object
    ("pick up the *lemon*", "hand me the *bread*"), not a pronoun, place, part, quantity ("a slice") or a noun
    that names no kind ("that *thing*": read as before, like a pronoun)."""
    if choice.action.role == "task" or choice.verb is None:
        return []
    return [c for c in reading.chunks
            if c.obj is None and not c.pronoun and c.role == "direct" and c.governor == choice.verb.index
            and c.part_word is None and c.head not in _FUNCTION and c.head not in _QUANTIFIERS
            and not _is_in(c.head, _GENERAL_NOUNS)
            and not _is_in(c.head, PLACES) and reading.kinds[c.end - 1] == "content"]


def _assumed_object(instruction: str, reading: _Reading, thing: _Chunk,
                    table: tuple[str, ...] | None) -> tuple[str, float, str]:
    """The one object on the table, taken to be the object a generic verb names that the knowledge lacks.

    Only when exactly one object is on the table and it was not recognised (:data:`UNKNOWN_OBJECT`) or its
    label is the named word; otherwise the sentence is declined: which object is meant cannot be told, and
    nothing is known of the named one.
    """
    name = " ".join(w for w in reading.tokens[thing.start:thing.end] if w not in _DET)
    label = table[0] if table is not None and len(table) == 1 else None
    same = label is not None and bool(set(_lemmas(label.split()[-1])) & set(_lemmas(thing.head)))
    if label == UNKNOWN_OBJECT or same:
        seen = (f"the one object on the table is labelled '{label}'" if same
                else "the one object on the table, which was not recognised, is taken to be it")
        return (label if same and label is not None else name,
                _CONF_ONE_ON_TABLE if same else _CONF_ASSUMED_UNKNOWN,
                f"the {name} is not an object the reasoner knows; {seen}; its parts are not known: any stable grasp")
    if table is None:
        raise _unknown_objects_error(instruction, [name])
    if not table:
        where = "the table is empty"
    elif label is not None:
        where = f"the one object on the table is {'a ' + label if label in OBJECTS else repr(label)}"
    else:
        where = f"which of the {len(table)} objects on the table {list(table)} it is cannot be told"
    raise _decline(instruction, f"a sentence naming one of the known objects {sorted(OBJECTS)}",
                   f"Not understood: the object '{name}' is not one the reasoner knows, and {where}. Name a "
                   "known object, or configure a VLM reasoner for other objects.")


def _part_statements(reading: _Reading, target: ObjectKnowledge) -> tuple[list[str], list[str]]:
    """(stated grasp parts, parts to keep free) of ``target`` from the sentence's own words."""
    tokens = reading.tokens
    stated: list[str] = []
    avoid: list[str] = []
    negated_from: int | None = None
    keep_clause = False
    for i, word in enumerate(tokens):
        if word in _CLAUSE_END:
            negated_from, keep_clause = None, False
            continue
        if word in _NEGATIONS:
            negated_from = i if negated_from is None else negated_from
        if word in _KEEP_ALONE and i + 1 < len(tokens) and tokens[i + 1] not in _SUBJECTS and not (
                word == "mind" and i + 1 < len(tokens) and tokens[i + 1].endswith("ing")):
            keep_clause = True
        if word in _KEEP:
            clause = tokens[i + 1:]
            end = next((k for k, w in enumerate(clause) if w in _CLAUSE_END), len(clause))
            keep_clause = keep_clause or any(w in _FREE for w in clause[:end])
        if not _is_in(word, _PART_WORDS) or reading.kinds[i] not in {"content", "func"}:
            continue
        part = part_named(target.name, word)
        if part is None:
            continue
        chunk = next((c for c in reading.chunks if c.start <= i < c.end), None)
        if chunk is not None and chunk.obj is not None and chunk.obj.name != target.name and chunk.head != word:
            continue
        owner = _owner_of(reading, i)
        if owner is not None and owner.name != target.name:
            continue  # "the bowl of the spoon" while the target is another object
        if negated_from is not None or keep_clause:
            avoid.append(part)
            continue
        j = (chunk.start if chunk is not None else i) - 1
        if j >= 0 and tokens[j] in {"by", "at"}:
            stated.append(part)
        elif chunk is not None and chunk.role == "direct" and chunk.governor is not None and _is_in(
                tokens[chunk.governor], _HOLD):
            stated.append(part)
    return stated, avoid


def _working_parts(action: ActionKnowledge, target: ObjectKnowledge, grasp: Sequence[str]) -> tuple[list[str], str]:
    """The parts to keep free of a tool used for a task it is not made for, whose own parts the action's do not
    name ("spread butter with the spatula": brushing keeps the bristles free; a spatula has none).

    The action's part words read as the target's parts first (a spatula's "head" is its blade); else, for an
    elongated tool, its working end: every part whose cue is not that of the part it is held by (the blade,
    not the handle). An upright object keeps no part free by this rule (which of its parts does the work is
    not known). Returns the parts and the sentence the rationale carries.
    """
    named = [p for p in (part_named(target.name, word) for word in action.parts_for(target.name, "avoid")) if p]
    if named:
        parts = list(dict.fromkeys(named))
        return parts, f"the {' and '.join(parts)} of the {target.name} is what '{action.action}' keeps free"
    if target.shape != "elongated":
        return [], ""
    held = [p for p in grasp if p in target.part_cues] or list(target.default_grasp)
    held_cues = {target.part_cues[p] for p in held}
    parts = [p for p, cue in target.part_cues.items() if cue not in held_cues and p not in held]
    if not parts:
        return [], ""
    return parts, (f"the {target.name} is held by its {held[0]}, so its working end, the {' and '.join(parts)}, "
                   "does the work and stays free")


def _owner_of(reading: _Reading, i: int) -> ObjectKnowledge | None:
    """The object named right after a part word ("the bowl *of the spoon*"), or None."""
    tokens = reading.tokens
    if i + 1 < len(tokens) and tokens[i + 1] == "of":
        chunk = next((c for c in reading.chunks if c.start > i + 1), None)
        if chunk is not None and chunk.start <= i + 3:
            return chunk.obj
    return None


def parse_instruction(instruction: str, config: ParseConfig | None = None, *,
                      objects_on_table: Sequence[str] | None = None) -> TaskSpec:
    """Parse a task sentence with the offline rule reasoner (see the module docstring).

    Parameters
    ----------
    instruction : str
        A task sentence in English ("Use the hammer to hit the nail.", "could you pass me
        that cup?", "I need to drive a nail into this board").
    config : ParseConfig, optional
        Similarity, its threshold and the confidence floor; defaults to ``ParseConfig()``.
    objects_on_table : sequence of str, optional
        What the caller knows is on the table: object names or aliases (``"mug"``,
        ``"travel_mug"``), :data:`UNKNOWN_OBJECT` (``"unknown"``) for an object it could not
        recognise, other words for objects the reasoner does not know. Used only when the
        sentence names no object ("pour it out"); a named object that is not there (all
        of them recognised) lowers the confidence. None: nothing is known.

    Returns
    -------
    TaskSpec
        ``source="rule"``; ``confidence`` as in the module docstring; the rationale says
        what was read and what was guessed.

    Raises
    ------
    InputError
        For an empty instruction or one over :data:`MAX_INSTRUCTION_CHARS`, a bad
        ``objects_on_table``, and every sentence the reasoner declines: an unknown verb,
        an unknown object where the grasped object should be, no object named and none
        to infer, several objects on the table that fit. The message says what was not
        understood (and lists the known objects or actions).
    """
    if not isinstance(instruction, str) or not instruction.strip():
        raise InputError(describe("instruction", "a non-empty task sentence", repr(instruction),
                                  "Say what to do with which object, e.g. 'Pour water from the travel mug.'"))
    if len(instruction) > MAX_INSTRUCTION_CHARS:
        raise InputError(describe("instruction", f"a task sentence of at most {MAX_INSTRUCTION_CHARS} characters",
                                  f"{len(instruction)} characters starting {instruction[:40]!r}",
                                  "Say what to do with which object in one sentence, e.g. 'Pour water from the "
                                  "travel mug.'"))
    if config is not None and not isinstance(config, ParseConfig):
        raise ConfigError(describe("config", "a ParseConfig or None", type(config).__name__))
    cfg = config or ParseConfig()
    table = _table_kinds(objects_on_table)
    reading = _classify(_tokens(instruction), cfg)
    named = {c.obj.name for c in reading.chunks if c.obj is not None and c.role != "destination"}
    choice = _choose_action(instruction, reading, named)
    target, object_confidence, object_note = _choose_object(instruction, reading, choice, table)
    action = choice.action
    confidence = round(choice.confidence * object_confidence, 3)
    notes = [n for n in (*reading.notes, *choice.notes, object_note) if n]
    if isinstance(target, str):  # an object the knowledge lacks, for a verb that needs none of its parts
        logger.debug("parsed %r: %s an unknown %s, confidence %.2f", instruction, action.action, target, confidence)
        return TaskSpec(instruction, action.action, target, (), (), "; ".join([action.rationale, *notes]), "rule",
                        confidence)

    grasp = list(action.parts_for(target.name, "grasp") or target.default_grasp)
    avoid = [p for p in action.parts_for(target.name, "avoid") if p in target.part_cues]
    rationale = [action.rationale]
    if not avoid and action.role == "task" and not action.fits(target.name):
        avoid, why = _working_parts(action, target, grasp)
        if avoid:
            rationale.append(why)
    for extra in choice.extras:
        added = [p for p in extra.parts_for(target.name, "avoid") if p in target.part_cues and p not in grasp]
        if added:
            avoid += added
            rationale.append(f"then {extra.action}: {extra.rationale}")
    stated, kept_free = _part_statements(reading, target)
    if action.action == "hang":  # "hang it by its handle": the handle goes on the hook
        stated = [p for p in stated if p not in action.parts_for(target.name, "avoid")]
    stated = [p for p in dict.fromkeys(stated) if p not in kept_free]
    if stated:  # the sentence says where to hold it: only there (the knowledge's other grasp parts are not asked for)
        grasp = stated
        avoid = [p for p in avoid if p not in stated]
        rationale.insert(0, f"the instruction says to hold it by the {' and '.join(stated)}")
    if kept_free:
        avoid = list(dict.fromkeys(kept_free)) + avoid
        rationale.insert(0, f"the instruction says to keep the {' and '.join(dict.fromkeys(kept_free))} free")
    avoid = list(dict.fromkeys(avoid))
    grasp = [p for p in dict.fromkeys(grasp) if p in target.part_cues and p not in avoid]
    if not grasp:  # the object's default grasp; only the sentence's own "keep free" parts still rule it out
        grasp = [p for p in target.default_grasp if p not in kept_free]
    if not grasp:
        raise _decline(instruction, "a grasp part left free by the instruction",
                       f"Not understood: every part of the {target.name} ({sorted(target.part_cues)}) is to be "
                       "kept free. Say which part to hold.")
    avoid = [p for p in avoid if p not in grasp]
    if notes:
        rationale.append("; ".join(notes))
    logger.debug("parsed %r: %s %s, grasp %s, avoid %s, confidence %.2f", instruction, action.action, target.name,
                 grasp, avoid, confidence)
    return TaskSpec(instruction, action.action, target.name, tuple(grasp), tuple(avoid), "; ".join(rationale),
                    "rule", confidence)
