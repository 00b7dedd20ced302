"""Offline-parser regressions seen on third-party objects: each a rule about the roles of words.

1. "can" is the object (a tin) where a noun stands, the modal elsewhere.
2. A generic verb's object the knowledge lacks is the one unrecognised object on the table, else declined;
   a functional task on an unknown object is never invented.
3. A one-word name read as another object's two-word name when its modifier is in the clause ("tea ... pot").
4. A stated grasp part is the grasp: the knowledge's other grasp parts are not added.
5. A tool used for a task it is not made for keeps its working end free ("spread butter with the spatula").
6. Fresh phrasings: a container the contents are left in is the source; a spoonful is scooping; a watering can
   is no tin.
"""

from __future__ import annotations

import pytest

from tograsp.core.errors import InputError
from tograsp.reasoning.knowledge import OBJECTS
from tograsp.reasoning.parse import UNKNOWN_OBJECT, confident_enough, parse_instruction

# the floor the pipeline applies (PipelineConfig.min_task_confidence); the parser's own default agrees
_PIPELINE_FLOOR = 0.6


# ---------------------------------------------------------------------------------------- 1. "can"


@pytest.mark.parametrize("sentence", [
    "Hand me the can.",
    "Pick up the can, please.",
    "Could you pass me that can?",
    "Grab my can and hand it over.",
    "Pick up can.",               # the object of a verb, no determiner
    "Hand me can.",               # past an indirect object
    "Lift the soda can.",         # after the modifiers of a noun phrase
    "Pick up the cans.",
])
def test_can_where_a_noun_stands_is_the_tin(sentence):
    task = parse_instruction(sentence)
    assert task.target_object == "tin"
    assert confident_enough(task)
    assert "read as a noun" in task.rationale


def test_handing_over_the_can_keeps_its_top_free():
    task = parse_instruction("Hand me the can.")
    assert task.action == "hand over"
    assert task.grasp_parts == ("body",) and "top" in task.avoid_parts
    assert task.confidence == 1.0


@pytest.mark.parametrize(("sentence", "action", "target"), [
    ("can you pass me the mug", "hand over", "mug"),
    ("Can you pour water from the kettle?", "pour", "kettle"),
    ("Hand me the mug so I can pour.", "hand over", "mug"),
    ("Please, can you hand me the cup?", "hand over", "cup"),
    ("Tell me, can you pass the mug?", "hand over", "mug"),  # a subject follows: the modal of a question
    ("The kettle can pour now, so pour from it.", "pour", "kettle"),  # a verb follows the noun phrase
])
def test_can_elsewhere_is_the_modal(sentence, action, target):
    task = parse_instruction(sentence)
    assert (task.action, task.target_object) == (action, target)
    assert "read as a noun" not in task.rationale


def test_both_senses_in_one_sentence():
    task = parse_instruction("Could you hand me the can so I can pour from it?")
    assert (task.action, task.target_object) == ("hand over", "tin")
    assert "top" in task.avoid_parts and "pour" in task.rationale  # the purpose is read through the modal
    assert task.rationale.count("read as a noun") == 1


def test_modal_can_purpose_still_adds_the_use():
    task = parse_instruction("Hand me the mug so I can pour.")
    assert "opening" in task.avoid_parts and "pour" in task.rationale


def test_a_can_label_on_the_table_is_the_tin():
    task = parse_instruction("Pick it up.", objects_on_table=("can",))
    assert task.target_object == "tin"
    assert parse_instruction("Pick it up.", objects_on_table=("soda can",)).target_object == "tin"


# ---------------------------------------------------------------------------------------- 2. unknown objects


@pytest.mark.parametrize("sentence", ["Pick up the lemon.", "Pick up the bread.", "Lift the bread.",
                                      "Move the lemon.", "Hand me the lemon.", "Could you pass me the bread?"])
def test_a_generic_verbs_unknown_object_is_the_one_unrecognised_object(sentence):
    task = parse_instruction(sentence, objects_on_table=(UNKNOWN_OBJECT,))
    named = sentence.rstrip(".?").split()[-1]
    assert task.target_object == named and task.target_object not in OBJECTS
    assert task.action in {"pick", "hand over"}
    assert task.grasp_parts == () and task.avoid_parts == ()  # nothing is known of its parts
    assert _PIPELINE_FLOOR <= task.confidence < 1.0
    assert confident_enough(task)
    assert "not an object the reasoner knows" in task.rationale and "not recognised" in task.rationale


def test_a_matching_label_is_surer_than_an_unrecognised_object():
    unknown = parse_instruction("Pick up the lemon.", objects_on_table=(UNKNOWN_OBJECT,))
    labelled = parse_instruction("Pick up the lemon.", objects_on_table=("lemon",))
    assert labelled.target_object == "lemon"
    assert unknown.confidence < labelled.confidence < 1.0
    assert "labelled 'lemon'" in labelled.rationale


def test_the_pipelines_second_reading_gets_the_object():
    # the pipeline reads again with ("unknown",) * n when the first reading (nothing known of the table) fails
    with pytest.raises(InputError, match="'lemon'"):
        parse_instruction("Pick up the lemon.")
    task = parse_instruction("Pick up the lemon.", objects_on_table=("unknown",) * 1)
    assert task.target_object == "lemon"


@pytest.mark.parametrize("table", [(UNKNOWN_OBJECT, UNKNOWN_OBJECT), (UNKNOWN_OBJECT, "mug"), ("lemon", "mug")])
def test_several_objects_on_the_table_decline_a_named_unknown_object(table):
    with pytest.raises(InputError, match=r"'bread' is not one the reasoner knows.*which of the 2 objects"):
        parse_instruction("Pick up the bread.", objects_on_table=table)


@pytest.mark.parametrize(("table", "match"), [(("knife",), "the one object on the table is a knife"),
                                               (("orange",), "the one object on the table is 'orange'"),
                                               ((), "the table is empty")])
def test_one_other_object_on_the_table_is_not_taken_for_the_named_one(table, match):
    # before: "pick up the bread" with a knife on the table picked the knife (the bread read as no object named)
    with pytest.raises(InputError, match=match):
        parse_instruction("Pick up the bread.", objects_on_table=table)


@pytest.mark.parametrize("sentence", ["Pour water from the jar.", "Hammer the nail with the rock.",
                                      "Cut the rope with the saw.", "Pick up the lemon with the tongs."])
def test_a_functional_task_or_an_unknown_tool_is_never_invented(sentence):
    with pytest.raises(InputError, match="known objects"):
        parse_instruction(sentence, objects_on_table=(UNKNOWN_OBJECT,))


def test_a_functional_task_on_an_unknown_patient_still_needs_its_tool():
    # "cut the lemon": the lemon is what is cut, never the object grasped; the knife is implied as before
    task = parse_instruction("Cut the lemon.", objects_on_table=(UNKNOWN_OBJECT,))
    assert (task.action, task.target_object) == ("cut", "knife")


def test_a_pronoun_object_is_not_an_unknown_object():
    # "something to cut the bread": the bread is cut's object, not what is handed over
    with pytest.raises(InputError, match="which object"):
        parse_instruction("Hand me something to cut the bread.", objects_on_table=(UNKNOWN_OBJECT,))


def test_a_synonym_verb_on_an_unknown_object_stays_above_the_floor():
    task = parse_instruction("Carry the lemon.", objects_on_table=(UNKNOWN_OBJECT,))
    assert task.target_object == "lemon" and task.action == "pick"
    assert _PIPELINE_FLOOR <= task.confidence < 0.7


def test_a_verbless_unknown_object_is_not_taken():
    # no verb says what to do with it: the rule needs a generic verb whose object it is
    with pytest.raises(InputError, match="'lemon'"):
        parse_instruction("the lemon", objects_on_table=(UNKNOWN_OBJECT,))


# ---------------------------------------------------------------------------------------- 3. "pot" with tea


@pytest.mark.parametrize("sentence", ["Pour tea from the pot.", "Serve tea from the pot, please.",
                                      "pour from the teapot", "Pour some tea from the tea pot."])
def test_a_pot_poured_with_tea_is_the_teapot_the_knowledge_calls_a_kettle(sentence):
    task = parse_instruction(sentence)
    assert (task.action, task.target_object) == ("pour", "kettle")
    assert task.grasp_parts == ("handle",) and {"spout", "lid"} <= set(task.avoid_parts)


def test_a_pot_without_tea_in_its_clause_stays_a_cooking_pot_that_keeps_its_opening_free():
    task = parse_instruction("Pour the soup from the pot.")
    assert (task.action, task.target_object) == ("pour", "pot")
    assert "opening" in task.avoid_parts and "opening" not in task.grasp_parts
    other_clause = parse_instruction("Hand me the pot so I can make tea.")
    assert other_clause.target_object == "pot"


def test_the_modifier_rule_comes_from_the_knowledges_names():
    # "milk box" is a carton's alias: a box poured with milk is the carton, a plain box stays a box
    assert parse_instruction("Pour the milk from the box.").target_object == "carton"
    assert parse_instruction("Pick up the box.").target_object == "box"


# ---------------------------------------------------------------------------------------- 4. stated grasp


def test_holding_the_mug_by_its_body_grasps_only_the_body():
    task = parse_instruction("Hold the mug by its body.")
    assert (task.action, task.target_object) == ("pick", "mug")
    assert task.grasp_parts == ("body",)
    assert "handle" not in task.avoid_parts  # the handle is not required to be free


def test_a_stated_body_with_a_pour_purpose_keeps_the_rim_free():
    task = parse_instruction("Hold the mug by its body so I can pour.")
    assert (task.action, task.target_object) == ("pour", "mug")
    assert task.grasp_parts == ("body",) and "opening" in task.avoid_parts


# ---------------------------------------------------------------------------------------- 5. working end


def test_spreading_butter_with_the_spatula_keeps_its_blade_free():
    task = parse_instruction("Spread butter with the spatula.")
    assert (task.action, task.target_object) == ("brush", "spatula")
    assert task.grasp_parts == ("handle",) and task.avoid_parts == ("blade",)
    assert confident_enough(task) and task.confidence < 1.0  # an unusual tool: its parts are guessed
    assert "working end" in task.rationale


@pytest.mark.parametrize(("sentence", "target", "avoid"), [
    ("Spread the butter with the knife.", "knife", ("blade",)),
    ("Stir the soup with the screwdriver.", "screwdriver", ("shaft", "tip")),
    ("Hit the nail with the spatula.", "spatula", ("blade",)),  # the hammer's "head" is a spatula's blade
])
def test_an_unusual_elongated_tool_keeps_its_working_end_free(sentence, target, avoid):
    task = parse_instruction(sentence)
    assert task.target_object == target
    assert task.grasp_parts == ("handle",) and task.avoid_parts == avoid


def test_an_unusual_upright_object_keeps_nothing_free_by_that_rule():
    assert parse_instruction("Hammer the nail with the mug.").avoid_parts == ()


def test_a_tool_made_for_the_task_is_unchanged():
    task = parse_instruction("Use a brush to brush some oil.")
    assert task.avoid_parts == ("bristles",) and task.confidence == 1.0


@pytest.mark.parametrize("sentence", ["pick that thing up", "Hand me the object."])
def test_a_noun_that_names_no_kind_is_not_a_named_unknown_object(sentence):
    # "thing" names no kind of object: it is read as before (declined for an unrecognised object, like "it")
    with pytest.raises(InputError):
        parse_instruction(sentence, objects_on_table=(UNKNOWN_OBJECT,))


# ---------------------------------------------------------------------------------------- found on the way


@pytest.mark.parametrize("sentence", ["Hand me the other one.", "Pick up the other.", "always the same"])
def test_a_phrase_of_determiners_only_is_a_pronoun_not_a_crash(sentence):
    # before: IndexError (an untyped crash) on a noun phrase with no content word
    try:
        task = parse_instruction(sentence, objects_on_table=("mug",))
    except InputError:
        return
    assert task.target_object == "mug"


# Fresh phrasings of the seventeenth sitting (the sentence suite's "fresh" rows), read wrong before the rules below.


@pytest.mark.parametrize("sentence", ["Pour out whatever is left in the travel mug.",
                                      "Pour the tea that is still in the kettle into the cup."])
def test_a_container_the_contents_are_left_in_is_the_source(sentence):
    spec = parse_instruction(sentence)
    assert spec.action == "pour" and spec.target_object in {"travel mug", "kettle"}


def test_in_after_the_poured_stuff_is_still_the_destination():
    # "pour the water in the cup": the cup is where it goes, not the container poured from
    with pytest.raises(InputError, match="object to pour"):
        parse_instruction("Pour the water in the cup.")


def test_a_spoonful_taken_with_the_spoon_is_scooping():
    spec = parse_instruction("Get a spoonful of flour with the spoon.")
    assert (spec.action, spec.target_object, spec.grasp_parts, spec.avoid_parts) == ("scoop", "spoon", ("handle",),
                                                                                      ("bowl",))
    assert confident_enough(spec) and "'get a spoonful' read as 'scoop'" in spec.rationale


@pytest.mark.parametrize("sentence", ["Pour water from the watering can.", "Pick up the trash can."])
def test_a_can_of_another_kind_is_not_the_tin(sentence):
    with pytest.raises(InputError):
        parse_instruction(sentence)
    assert parse_instruction("Pour the soup from the can.").target_object == "tin"  # the tin still is
