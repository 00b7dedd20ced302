"""The rule reasoner's task knowledge and instruction parser (Hi-RAGrasp 2.1, offline)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tograsp.core.errors import ConfigError, InputError
from tograsp.core.records import TaskSpec
from tograsp.reasoning.knowledge import ACTIONS, OBJECTS, VERB_SYNONYMS, find_action, find_object, part_cue, part_named
from tograsp.reasoning.parse import ParseConfig, confident_enough, offline_similarity, parse_instruction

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


def test_hang_takes_the_body_and_keeps_the_handle_and_the_rim_free():
    task = parse_instruction("Hang the cup on the cup holder")
    assert task.grasp_parts == ("body",)
    assert task.avoid_parts == ("handle", "opening")  # the rim is a lip-contact surface of clean tableware


def test_hang_by_the_handle_names_what_goes_on_the_hook_not_the_grasp():
    task = parse_instruction("Hang the mug by its handle on the hook")
    assert task.grasp_parts == ("body",)
    assert task.avoid_parts == ("handle", "opening")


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
# Verbs with a second sense in the synonym table ("serve": pouring, or scooping with a spoon) are read
# by the object they are done with, which the first-verb finder of the knowledge does not look at.
_ONE_SENSE = {v for _, v in _ALL_VERBS if not VERB_SYNONYMS.get(v)}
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
    if word in _ONE_SENSE:
        assert task.action == find_action(sentence).action
    if action != "pick" and not _NAME_IS_A_VERB[obj] and word in _ONE_SENSE:  # a task verb names its own action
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
    # a known object alone is not enough any more: an unknown verb ("juggle the mug") is declined
    try:
        task = parse_instruction(text)
    except InputError as exc:
        assert str(exc).startswith("instruction: expected")
    else:
        assert task.target_object in OBJECTS
        assert task.action in ACTIONS
        assert 0.0 <= task.confidence <= 1.0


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


# ------------------------------------------------------------- regressions: held-out paraphrases that failed


def test_a_purpose_clause_adds_the_constraints_of_the_use_to_a_hand_over():
    # failure 1: "the first verb wins" read a hand-over with the rim unprotected
    task = parse_instruction("hand me the mug so I can empty it into the sink")
    assert (task.action, task.target_object) == ("hand over", "mug")
    assert "opening" in task.avoid_parts and "handle" in task.avoid_parts
    assert task.grasp_parts == ("body",)
    assert "pour" in task.rationale


@pytest.mark.parametrize("sentence", ["comb my hair", "Comb the hair."])
def test_a_verb_is_not_read_as_the_object(sentence):
    # failure 2: "comb" was taken for the object and the action was lost (a pick at 0.5)
    task = parse_instruction(sentence)
    assert (task.action, task.target_object) == ("comb", "comb")
    assert task.grasp_parts == ("grip",) and "teeth" in task.avoid_parts
    assert confident_enough(task)


def test_an_unnamed_object_is_taken_from_the_table_when_the_action_fits_it():
    # failure 3: refused although one object is on the table
    sentence = "I need to drive a nail into this board"
    known = parse_instruction(sentence, objects_on_table=("hammer",))
    unknown = parse_instruction(sentence, objects_on_table=("unknown",))
    for task in (known, unknown):
        assert (task.action, task.target_object) == ("hammer", "hammer")
        assert task.grasp_parts == ("handle",) and task.avoid_parts == ("head",)
        assert confident_enough(task)
    assert unknown.confidence < known.confidence < 1.0  # the hammer was implied, then seen


def test_dragging_a_hammer_to_clear_crumbs_is_sweeping_with_its_head():
    # failure 4: read as a generic pick; the task table's sweep takes the head (require_touch head)
    task = parse_instruction("drag the hammer across the table to clear crumbs")
    assert (task.action, task.target_object) == ("sweep", "hammer")
    assert task.grasp_parts == ("head",)
    assert task.rationale == parse_instruction("Sweep the hammer across the table").rationale + \
        "; 'drag' read as 'sweep' (similarity 0.90)"


def test_passing_a_cup_keeps_its_opening_free():
    # failure 5: "could you pass me that cup" left the rim unprotected
    task = parse_instruction("could you pass me that cup")
    assert (task.action, task.target_object) == ("hand over", "cup")
    assert task.grasp_parts == ("body",)
    assert {"opening", "handle"} <= set(task.avoid_parts)
    assert task.confidence == 1.0


def test_a_low_confidence_spec_is_not_confident_enough_to_execute():
    # failure 6: specs of confidence 0.5 executed with no warning
    task = parse_instruction("the kettle")
    assert task.confidence == 0.5
    assert ParseConfig().min_confidence > 0.5
    assert not confident_enough(task)
    assert confident_enough(task, ParseConfig(min_confidence=0.5))
    assert confident_enough(parse_instruction("Pour water from the kettle."))


# ---------------------------------------------------------------------------------------- sentences


@pytest.mark.parametrize(("sentence", "action", "target"), [
    ("Could you please pour me a cup of tea from the kettle?", "pour", "kettle"),  # the source, not "a cup of"
    ("Would you mind slicing the bread with the knife?", "cut", "knife"),
    ("I'd like you to empty the travel mug into the sink.", "pour", "travel mug"),
    ("Please use the mallet to knock the peg in.", "hammer", "hammer"),
    ("Kindly stir the tea with the spoon.", "scoop", "spoon"),
    ("Can I have the mug, please?", "hand over", "mug"),
    ("Pick up the kettle and pour hot water into the mug.", "pour", "kettle"),  # the mug is the destination
    ("Hang the cup up on the mug tree.", "hang", "cup"),  # "mug tree" is a place
    ("Brush the crumbs off the table with the hammer.", "sweep", "hammer"),  # the sense that fits the hammer
    ("Brush some oil onto the pan.", "brush", "brush"),  # the verb names its tool
    ("Put the mug on the hook.", "hang", "mug"),  # a generic verb read by its destination
    ("Can you run the comb through my hair?", "comb", "comb"),  # unknown verb read from its patient
])
def test_sentences_are_read_by_role(sentence, action, target):
    task = parse_instruction(sentence)
    assert (task.action, task.target_object) == (action, target)
    assert confident_enough(task)


@pytest.mark.parametrize(("sentence", "target", "avoid"), [
    ("Cut the bread, but don't touch the blade.", "knife", "blade"),
    ("Pick up the kettle without touching the spout.", "kettle", "spout"),
    ("Take the cup but don't touch the rim.", "cup", "opening"),
    ("Grab the fork, and keep your fingers off the prongs.", "fork", "tines"),
    ("Hold the spoon, keeping the bowl clean.", "spoon", "bowl"),
    ("Lift the mug, mind the handle.", "mug", "handle"),
])
def test_negations_add_parts_to_keep_free(sentence, target, avoid):
    task = parse_instruction(sentence)
    assert task.target_object == target
    assert avoid in task.avoid_parts and avoid not in task.grasp_parts


def test_a_negated_part_wins_over_a_stated_one_and_over_the_knowledge():
    task = parse_instruction("Grab the hammer, but not by the head.")
    assert task.grasp_parts == ("handle",) and task.avoid_parts == ("head",)
    # the knowledge grasps a kettle's handle for pouring; the user says otherwise
    task = parse_instruction("Pour from the kettle without touching the handle.")
    assert "handle" not in task.grasp_parts and "handle" in task.avoid_parts


def test_forbidding_every_part_is_declined():
    with pytest.raises(InputError, match="every part of the knife"):
        parse_instruction("Cut the bread with the knife, but don't touch the handle or the blade.")


def test_a_negated_task_verb_is_not_the_task():
    assert parse_instruction("Don't pour it, just hand me the mug.").action == "hand over"


@pytest.mark.parametrize(("sentence", "word"), [
    ("Juggle the mug.", "juggle"),
    ("Frobnicate the mug.", "frobnicate"),
    ("xyzzy the kettle", "xyzzy"),
])
def test_an_unknown_verb_is_declined_naming_it(sentence, word):
    with pytest.raises(InputError, match=f"Not understood: the verb '{word}'"):
        parse_instruction(sentence)


@pytest.mark.parametrize(("sentence", "word"), [
    ("Cut the paper with the scissors.", "scissors"),
    ("Hammer the nail with the wrench.", "wrench"),
    ("Pour tea from the samovar.", "samovar"),
    ("Pick up the phone.", "phone"),
    ("Hand me the stapler.", "stapler"),
])
def test_an_unknown_object_in_the_objects_place_is_declined_naming_it(sentence, word):
    with pytest.raises(InputError, match="known objects") as info:
        parse_instruction(sentence)
    assert repr(word) in str(info.value)


def test_an_implied_tool_needs_a_known_patient():
    task = parse_instruction("Cut the bread.")
    assert (task.action, task.target_object) == ("cut", "knife") and task.confidence == 0.7
    with pytest.raises(InputError, match="'wall'"):
        parse_instruction("Paint the wall.")  # brushing, but a wall is not something the knowledge brushes


def test_an_ambiguous_or_unfitting_table_is_declined():
    with pytest.raises(InputError, match="which of"):
        parse_instruction("Pour it into the sink.", objects_on_table=("mug", "kettle"))
    with pytest.raises(InputError, match="none of the objects on the table"):
        parse_instruction("Cut it.", objects_on_table=("mug",))
    with pytest.raises(InputError, match="which object"):
        parse_instruction("Pour it.")  # pouring implies no one container


def test_objects_on_table_accepts_aliases_and_underscored_names():
    for table in (("travel_mug",), ("Travel Mug",), ("tumbler",)):
        assert parse_instruction("Pour it out.", objects_on_table=table).target_object == "travel mug"
    assert parse_instruction("Pour it out.", objects_on_table=("thermos",)).target_object == "thermos"
    # the one fitting object among several
    task = parse_instruction("Cut the cheese.", objects_on_table=("mug", "knife", "unknown"))
    assert task.target_object == "knife" and task.confidence == 0.9


@given(st.permutations(["mug", "knife", "box", "plate"]))
def test_the_order_of_the_objects_on_the_table_does_not_matter(table):
    task = parse_instruction("I need to slice some cheese.", objects_on_table=table)
    assert (task.target_object, task.confidence) == ("knife", 0.9)


def test_a_named_object_missing_from_a_recognised_table_lowers_the_confidence():
    task = parse_instruction("Pour water from the kettle.", objects_on_table=("mug",))
    assert task.target_object == "kettle" and not confident_enough(task)
    assert parse_instruction("Pour water from the kettle.", objects_on_table=("unknown",)).confidence == 1.0


@pytest.mark.parametrize("bad", ["mug", 3, [None], [""]])
def test_bad_objects_on_table_are_rejected(bad):
    with pytest.raises(InputError, match="objects_on_table"):
        parse_instruction("Pour it out.", objects_on_table=bad)


def test_confidence_orders_the_ways_a_spec_was_found():
    exact = parse_instruction("Hit the nail with the hammer.").confidence
    synonym = parse_instruction("Tap the nail with the hammer.").confidence
    tool_named_by_verb = parse_instruction("Hammer the nail.").confidence
    implied = parse_instruction("Strike the nail.").confidence
    unusual = parse_instruction("Hit the nail with the mug.").confidence
    assert exact == 1.0
    assert 1.0 > synonym == tool_named_by_verb > unusual > implied >= ParseConfig().min_confidence


# ---------------------------------------------------------------------------------------- config, similarity


def test_old_positional_call_and_config_work():
    a = parse_instruction("Pour water from the kettle.")
    b = parse_instruction("Pour water from the kettle.", None)
    c = parse_instruction("Pour water from the kettle.", ParseConfig())
    assert a == b == c


def test_a_caller_similarity_maps_unknown_verbs():
    def similarity(word, verb):
        return 1.0 if (word, verb) == ("frobnicate", "pour") else 0.0

    with pytest.raises(InputError, match="frobnicate"):
        parse_instruction("Frobnicate the kettle.")
    task = parse_instruction("Frobnicate the kettle.", ParseConfig(similarity=similarity))
    assert task.action == "pour" and task.confidence == 1.0
    # the caller's similarity replaces the offline default (and its synonym table)
    assert parse_instruction("Drag the kettle.").action == "sweep"
    with pytest.raises(InputError, match="'drag'"):
        parse_instruction("Drag the kettle.", ParseConfig(similarity=similarity))


def test_a_similarity_returning_nan_is_rejected():
    with pytest.raises(InputError, match="finite"):
        parse_instruction("Frobnicate the kettle.", ParseConfig(similarity=lambda a, b: float("nan")))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"similarity": "minilm"}, "callable"),
    ({"similarity_threshold": 1.5}, "similarity_threshold"),
    ({"min_confidence": -0.1}, "min_confidence"),
    ({"min_confidence": True}, "min_confidence"),
])
def test_bad_parse_config_is_rejected(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ParseConfig(**kwargs)


def test_confident_enough_rejects_non_specs():
    with pytest.raises(InputError, match="TaskSpec"):
        confident_enough("pour")


def test_offline_similarity_basics():
    assert offline_similarity("pour", "pour") == 1.0
    assert offline_similarity("drag", "sweep") == 0.9  # the synonym table
    assert offline_similarity("hamer", "hammer") >= ParseConfig().similarity_threshold  # spelling
    assert offline_similarity("kick", "pick") < ParseConfig().similarity_threshold  # short words: trigrams only
    assert offline_similarity("juggle", "knock") < 0.5


@given(a=st.text(alphabet="abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=12),
       b=st.text(alphabet="abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=12))
def test_offline_similarity_is_in_the_unit_interval_and_one_only_for_equal_words(a, b):
    value = offline_similarity(a, b)
    assert 0.0 <= value <= 1.0
    assert (value == 1.0) == (a == b)


def test_part_named_reads_peoples_words_for_parts():
    assert part_named("cup", "rim") == "opening"
    assert part_named("comb", "handle") == "grip"  # the comb's handle is its grip
    assert part_named("spoon", "head") == "bowl"
    assert part_named("fork", "prongs") == "tines"
    assert part_named("knife", "edge") == "blade"
    assert part_named("travel mug", "handle") is None
    assert part_named("unicorn", "horn") is None


def test_every_action_tool_and_patient_is_consistent_with_the_objects():
    for action in ACTIONS.values():
        assert all(tool in OBJECTS for tool in action.tools), action.action
        assert action.implied_tool is None or action.implied_tool in action.tools
        assert action.role in ("task", "transfer", "generic")
    for word, verbs in VERB_SYNONYMS.items():
        assert all(any(v in a.verbs for a in ACTIONS.values()) for v in verbs), word


def test_a_word_inside_a_known_objects_name_is_not_read_as_a_patient():
    # "pan" is what one brushes oil on, but in "the frying pan" it names the object
    task = parse_instruction("Use the frying pan to pick.")
    assert (task.action, task.target_object) == ("pick", "frying pan")


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


def test_an_instruction_over_the_length_limit_is_declined_at_once():
    import time

    from tograsp.reasoning.parse import MAX_INSTRUCTION_CHARS

    started = time.perf_counter()
    with pytest.raises(InputError, match=f"at most {MAX_INSTRUCTION_CHARS} characters"):
        parse_instruction("pick up the box " * 20000)  # read in quadratic time before the limit
    with pytest.raises(InputError, match="characters"):
        parse_instruction("a" * 1_000_000)
    assert time.perf_counter() - started < 2


def test_a_long_clause_of_objects_is_read_in_linear_time():
    import time

    started = time.perf_counter()
    parse_instruction(("pour the tea from the pot " * 80)[:2000])  # one clause, every 'pot' re-read with 'tea'
    assert time.perf_counter() - started < 2
