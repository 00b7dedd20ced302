"""The rule reasoner's task knowledge and instruction parser (Hi-RAGrasp 2.1, offline)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.errors import InputError
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import ACTIONS, OBJECTS, find_action, find_object, part_cue
from tograsp.reasoning.parse import parse_instruction

# ---------------------------------------------------------------------------------------- smoke


def test_parse_returns_a_rule_taskspec_that_keeps_the_sentence():
    sentence = "Pour water from the travel mug."
    task = parse_instruction(sentence)
    assert isinstance(task, TaskSpec)
    assert task.instruction == sentence
    assert task.source == "rule"
    assert task.rationale  # the record carries a reason


def test_knowledge_tables_are_consistent():
    for name, obj in OBJECTS.items():
        assert obj.name == name
        assert obj.shape in ("upright", "elongated")
        assert obj.default_grasp and all(part in obj.part_cues for part in obj.default_grasp)
    for name, action in ACTIONS.items():
        assert action.action == name
        assert action.verbs and all(v == v.lower() for v in action.verbs)
        assert all(action.approach_for(obj) in ("side", "top", "any") for obj in OBJECTS)
        assert set(action.preferred_heights) <= {"lower", "middle", "upper"}


# ---------------------------------------------------------------------------------------- correctness

# sentence, action, target, grasp parts (exact, in order), parts that must be avoided (subset)
CASES = [
    ("Pour water from the travel mug.", "pour", "travel mug", ("body",), {"opening", "lid"}),
    ("Pour water from the kettle.", "pour", "kettle", ("handle",), {"spout", "lid"}),
    ("Hammer a nail with the hammer.", "hammer", "hammer", ("handle",), {"head"}),
    ("Grasp the hammer to beat nail", "hammer", "hammer", ("handle",), {"head"}),
    ("Sweep the hammer across the table", "sweep", "hammer", ("head",), set()),
    ("Cut with the knife", "cut", "knife", ("handle",), {"blade"}),
    ("Grasp the fork to poke", "poke", "fork", ("handle",), {"tines"}),
    ("Use the spoon to scoop", "scoop", "spoon", ("handle",), {"bowl"}),
    ("Comb with a comb", "comb", "comb", ("grip",), {"teeth"}),
    ("Use a brush to brush some oil", "brush", "brush", ("handle",), {"bristles"}),
    ("Hang the cup on the cup holder", "hang", "cup", ("body",), {"handle"}),
    ("pick up the box", "pick", "box", ("body",), set()),
    ("Hit the nails with the hammers", "hammer", "hammer", ("handle",), {"head"}),
    ("Pour tea from the teapot", "pour", "kettle", ("handle",), {"spout", "lid"}),
]


@pytest.mark.parametrize(("sentence", "action", "target", "grasp", "avoid"), CASES,
                         ids=[c[0] for c in CASES])
def test_parse_table(sentence, action, target, grasp, avoid):
    task = parse_instruction(sentence)
    assert task.action == action
    assert task.target_object == target
    assert task.grasp_parts == grasp
    assert avoid <= set(task.avoid_parts)
    assert task.source == "rule"
    assert task.confidence == 1.0


def test_kettle_pour_takes_the_handle_first_and_keeps_the_spout_free():
    task = parse_instruction("Pour water from the kettle.")
    assert task.grasp_parts[0] == "handle"
    assert "spout" in task.avoid_parts and "spout" not in task.grasp_parts


def test_sweeping_with_a_hammer_takes_the_head_not_the_handle():
    sweep = parse_instruction("Sweep the hammer across the table")
    hammer = parse_instruction("Hammer a nail with the hammer.")
    assert sweep.grasp_parts == ("head",) and "head" not in sweep.avoid_parts
    assert hammer.grasp_parts == ("handle",) and hammer.avoid_parts == ("head",)
    assert sweep.rationale != hammer.rationale


def test_a_task_verb_beats_a_generic_pick_verb_whatever_the_word_order():
    # "grasp" comes first in the sentence, but "beat" names the task
    assert find_action("Grasp the hammer to beat nail").action == "hammer"
    assert find_action("grasp the kettle").action == "pick"


def test_hang_takes_the_body_and_keeps_the_handle_free():
    task = parse_instruction("Hang the cup on the cup holder")
    assert task.grasp_parts == ("body",)
    assert task.avoid_parts == ("handle",)


def test_hang_by_the_handle_names_what_goes_on_the_hook_not_the_grasp():
    task = parse_instruction("Hang the mug by its handle on the hook")
    assert task.grasp_parts == ("body",)
    assert task.avoid_parts == ("handle",)


def test_stated_part_wins_over_the_knowledge():
    default = parse_instruction("hold the mug")
    stated = parse_instruction("hold the mug by its body")
    assert default.grasp_parts[0] == "handle"  # the mug's default grasp
    assert stated.grasp_parts[0] == "body"
    assert "body" not in stated.avoid_parts
    assert "body" in stated.rationale


def test_stated_part_is_removed_from_the_avoid_parts():
    # pouring keeps the kettle's spout free, unless the user says to hold it there
    task = parse_instruction("Pour from the kettle holding it by the spout")
    assert task.grasp_parts[0] == "spout"
    assert "spout" not in task.avoid_parts
    assert "lid" in task.avoid_parts


def test_stated_unknown_part_is_ignored():
    task = parse_instruction("Pour water from the travel mug by its handle")  # a travel mug has none
    assert task.grasp_parts == parse_instruction("Pour water from the travel mug.").grasp_parts


def test_known_object_without_a_verb_is_a_pick_with_lower_confidence():
    task = parse_instruction("the kettle")
    assert task.action == "pick"
    assert task.target_object == "kettle"
    assert task.confidence < 1.0
    assert task.grasp_parts == OBJECTS["kettle"].default_grasp


def test_plural_forms_name_the_object():
    assert parse_instruction("Hammer the nail with one of the hammers").target_object == "hammer"
    assert find_object("stack the boxes").name == "box"
    assert find_object("the brushes").name == "brush"


def test_longest_name_wins():
    assert parse_instruction("Pour water from the travel mug.").target_object == "travel mug"
    assert parse_instruction("Pour water from the mug.").target_object == "mug"
    # both names in one sentence: the longer one wins, whatever the order
    assert find_object("put the mug next to the travel mug").name == "travel mug"
    assert find_object("put the travel mug next to the mug").name == "travel mug"


def test_aliases_name_their_object():
    for obj in OBJECTS.values():
        for alias in obj.aliases:
            found = find_object(f"look at the {alias} over there")
            assert found is not None and found.name == obj.name, alias


def test_possessive_is_read_as_the_object():
    task = parse_instruction("Pour water from the kettle's body")
    assert task.target_object == "kettle"


def test_mug_pour_avoids_only_parts_the_mug_has():
    task = parse_instruction("Pour water from the mug.")
    assert task.avoid_parts == ("opening",)  # a mug has no lid in the knowledge
    assert all(p in OBJECTS["mug"].part_cues for p in task.avoid_parts)


# ---------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("bad", ["", "   ", "\n\t"])
def test_empty_instruction_is_rejected(bad):
    with pytest.raises(InputError, match="instruction: expected a non-empty task sentence"):
        parse_instruction(bad)


@pytest.mark.parametrize("bad", [None, 3, b"pour the mug", ["pour the mug"]])
def test_non_string_instruction_is_rejected(bad):
    with pytest.raises(InputError, match="non-empty task sentence"):
        parse_instruction(bad)


def test_unknown_object_lists_the_known_objects():
    with pytest.raises(InputError, match="known objects") as info:
        parse_instruction("fetch the unicorn")
    message = str(info.value)
    assert "unicorn" in message
    for name in OBJECTS:
        assert repr(name) in message  # the sorted list of known names


def test_find_object_rejects_non_strings():
    with pytest.raises(InputError, match="text: expected a string, got int"):
        find_object(5)


# ---------------------------------------------------------------------------------------- knowledge helpers


def test_find_object_basics():
    assert find_object("Pour water from the kettle").name == "kettle"
    assert find_object("KETTLE").name == "kettle"  # case-insensitive
    assert find_object("a unicorn") is None
    assert find_object("") is None
    assert find_object("the mugwort") is None  # whole words only
    assert find_object("the teapot").name == "kettle"  # alias, and "pot" inside "teapot" does not count twice


def test_find_action_basics():
    assert find_action("Slice the bread").action == "cut"
    assert find_action("CUT it").action == "cut"
    assert find_action("the kettle") is None
    assert find_action("") is None
    assert find_action("cutting board") is None  # whole words only: "cutting" is not a verb of the knowledge
    # the first task verb in word order wins
    assert find_action("sweep then hammer").action == "sweep"
    assert find_action("cut then sweep").action == "cut"


def test_part_cue_basics():
    assert part_cue("kettle", "handle") == "handle-like protrusion"
    assert part_cue("kettle", "spout") == "spout-like protrusion"
    assert part_cue("travel mug", "lid") == "top"
    assert part_cue("hammer", "handle") == "narrow end"
    assert part_cue("knife", "handle") == "thick end"
    assert part_cue("knife", "wheel") is None
    assert part_cue("unicorn", "horn") is None


def test_parts_for_falls_back_to_the_star_entry():
    pour = ACTIONS["pour"]
    assert pour.parts_for("kettle", "grasp") == ("handle",)
    assert pour.parts_for("travel mug", "grasp") == ("body",)  # "*"
    assert pour.parts_for("kettle", "avoid") == ("spout", "lid")
    assert ACTIONS["pick"].parts_for("box", "grasp") == ()


# ---------------------------------------------------------------------------------------- properties

_ALL_VERBS = [(action.action, verb) for action in ACTIONS.values() for verb in action.verbs]
# Verbs that are themselves object words ("hammer", "spoon", "scoop", "comb", "brush") are
# left out here: see test_a_verb_that_is_also_an_object_word_does_not_steal_the_target below.
_PLAIN_VERBS = [(a, v) for a, v in _ALL_VERBS if find_object(v) is None]
# Object names that are also task verbs ("brush", "comb", "hammer", "spoon") can be read as the
# verb when they come first: see test_an_object_name_before_the_verb_is_not_read_as_the_task.
_NAME_IS_A_VERB = {name: any(find_action(word) is not None and find_action(word).action != "pick"
                             for word in name.split()) for name in OBJECTS}
_TEMPLATES = ["{verb} the {name}", "Please {verb} with the {name}.", "Use the {name} to {verb}.",
              "{Verb} the two {name}s now"]


def test_most_verbs_are_plain_words():
    # guards the property below against silently testing nothing
    assert len(_PLAIN_VERBS) > 0.8 * len(_ALL_VERBS)
    assert {a for a, _ in _PLAIN_VERBS} == set(ACTIONS)


@given(obj=st.sampled_from(sorted(OBJECTS)), verb=st.sampled_from(_PLAIN_VERBS), template=st.sampled_from(_TEMPLATES))
def test_any_verb_with_any_object_names_that_object(obj, verb, template):
    action, word = verb
    sentence = template.format(verb=word, Verb=word.capitalize(), name=obj)
    task = parse_instruction(sentence)
    assert task.target_object == obj
    assert task.source == "rule"
    assert task.action == find_action(sentence).action
    if action != "pick" and not _NAME_IS_A_VERB[obj]:  # a task verb names its own action
        assert task.action == action


@given(obj=st.sampled_from(sorted(OBJECTS)), verb=st.sampled_from(_ALL_VERBS), template=st.sampled_from(_TEMPLATES))
def test_parsed_parts_are_disjoint_and_known(obj, verb, template):
    sentence = template.format(verb=verb[1], Verb=verb[1].capitalize(), name=obj)
    task = parse_instruction(sentence)
    cues = OBJECTS[task.target_object].part_cues
    assert task.grasp_parts, sentence  # always something to take
    assert not set(task.grasp_parts) & set(task.avoid_parts), sentence
    assert all(part in cues for part in task.grasp_parts + task.avoid_parts), sentence
    assert len(set(task.grasp_parts)) == len(task.grasp_parts)
    assert 0.0 <= task.confidence <= 1.0


@given(text=st.text(max_size=40))
def test_parse_either_succeeds_with_a_known_object_or_raises_input_error(text):
    try:
        task = parse_instruction(text)
    except InputError:
        assert not text.strip() or find_object(text) is None
    else:
        assert task.target_object in OBJECTS
        assert task.action in ACTIONS


# ------------------------------------------------------------- words that are both verbs and objects


@pytest.mark.parametrize(("sentence", "target"), [
    ("Scoop the sugar with the cup.", "cup"),
    ("Use the mug to hammer the nail.", "mug"),
    ("Brush the box clean.", "box"),
    ("Brush the mug clean.", "mug"),
])
def test_a_verb_that_is_also_an_object_word_does_not_steal_the_target(sentence, target):
    assert parse_instruction(sentence).target_object == target


@pytest.mark.parametrize(("sentence", "action"), [
    ("Use the hammer to sweep the crumbs off the table.", "sweep"),
    ("Use the brush to pour the oil.", "pour"),
    ("Take the comb and hang it on the hook.", "hang"),
    ("Hammer a nail with the hammer.", "hammer"),
    ("Use a brush to brush some oil", "brush"),
    ("Comb with a comb", "comb"),
])
def test_an_object_name_before_the_verb_is_not_read_as_the_task(sentence, action):
    assert parse_instruction(sentence).action == action
