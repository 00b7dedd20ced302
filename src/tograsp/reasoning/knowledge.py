"""The offline reasoner's own task knowledge: objects, their parts, and what each task needs.

This is the rule reasoner's knowledge, written for reasoning, not for judging: it
names objects and their parts as a person would ("the kettle's handle"), says which
parts a task uses and which must stay free, and ties each part to a **geometric cue**
that :mod:`tograsp.perception.parts` can find in a depth image without any learned
model ("handle-like protrusion", "narrow end", "top"). It shares nothing with the
evaluation's task table (in the benchmark package), which judges outcomes from physics.

The cues are heuristics and say so: a hammer's handle is its narrow end, a knife's
its thick end (the blade is a thin plate), a kettle's handle a handle-like protrusion
(a side loop or grip, one of a pair of side handles, or an arch over its top: every
label with those words), a spout a side protrusion that rises to an outlet near the
top, a pan's cooking surface the ``"inside"`` seen through its rim. A retrieved
experience or a VLM replaces them when available. The labels are those of
:mod:`tograsp.perception.parts`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from tograsp.core.errors import InputError, describe

__all__ = ["ObjectKnowledge", "ActionKnowledge", "OBJECTS", "ACTIONS", "find_object", "find_action",
           "part_cue", "label_matches", "label_is_part", "label_word_part", "part_named", "touch_only_cues",
           "touch_only_parts", "only_untouched", "Approach", "ActionRole", "PART_WORDS", "PLACES", "VERB_SYNONYMS",
           "MASS_KG", "PART_DENSITIES", "HOLLOW_DENSITY_KG_M3", "SOLID_DENSITY_KG_M3"]

Approach = Literal["side", "top", "any"]
ActionRole = Literal["task", "transfer", "generic"]


@dataclass(frozen=True)
class ObjectKnowledge:
    """What the reasoner knows about one kind of object.

    Attributes
    ----------
    name : str
        Canonical name (``"travel mug"``).
    aliases : tuple of str
        Other words for it, lower case (``("tumbler", "travel cup")``).
    shape : {"upright", "elongated"}
        How it usually stands on a table: upright containers, or tools lying flat.
    part_cues : Mapping[str, str]
        Part name -> the geometric cue label that finds it (see the module docstring).
    default_grasp : tuple of str
        Parts to take when the task does not say (most preferred first).
    height_m : tuple of float
        Typical (low, high) height of what one camera sees of it resting on a table, metres
        (real-world sizes, the source beside each row in :data:`OBJECTS`).
    length_m : tuple of float
        Typical (low, high) length of its footprint, metres.
    part_words : Mapping[str, str]
        Words a person uses for a part of this object in particular -> the part
        (``{"head": "bowl"}`` for a spoon); general words are in :data:`PART_WORDS`.
    width_m : tuple of float
        Typical (low, high) width of the widest cross-section of its footprint, across its
        length, metres (a hammer's head, a spoon's bowl, a brush's bristles); (0, 1) where it
        says nothing (upright objects).
    taper : tuple of float
        Typical (low, high) ratio of the footprint's widest cross-section to its median one
        (1 for a uniform strip: a comb, a table knife; a spoon's bowl on its handle, a
        hammer's head on its shaft much more); (1, 11) where it says nothing.
    label_words : Mapping[str, str]
        Label word -> part: on this object a candidate whose label carries the word is that
        part and no other, whatever cue it also matches (a kettle's ``"flat"`` handle-like
        protrusion is its spout seen side-on, see :func:`label_is_part`).
    """

    name: str
    aliases: tuple[str, ...]
    shape: Literal["upright", "elongated"]
    part_cues: Mapping[str, str]
    default_grasp: tuple[str, ...]
    height_m: tuple[float, float] = (0.0, 1.0)
    length_m: tuple[float, float] = (0.0, 1.0)
    part_words: Mapping[str, str] = field(default_factory=dict)
    width_m: tuple[float, float] = (0.0, 1.0)
    taper: tuple[float, float] = (1.0, 11.0)
    label_words: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class ActionKnowledge:
    """What one task verb needs of the grasp.

    Attributes
    ----------
    action : str
        Canonical verb (``"pour"``).
    verbs : tuple of str
        Words of the instruction that name it (lower case, matched as whole words).
    grasp_parts : Mapping[str, tuple of str]
        Object name -> parts to take (``"*"`` = any object not listed).
    avoid_parts : Mapping[str, tuple of str]
        Object name -> functional parts that must stay free (``"*"`` as above).
    approach : Mapping[str, {"side", "top", "any"}]
        Object name -> preferred approach (``"*"`` = any object not listed): ``"side"``
        keeps the top clear (pouring from a container held by its body).
    preferred_heights : tuple of str
        Height tags (``"lower"``, ``"middle"``, ``"upper"``) preferred, best first.
    rationale : str
        One sentence the record carries.
    role : {"task", "transfer", "generic"}
        ``"task"``: the verb says what the object is used for; ``"transfer"``: the object
        goes to a person, who then uses it (a purpose clause, "so I can pour", adds that
        use's avoid parts); ``"generic"``: no task constraint (a task verb elsewhere in the
        sentence, "grab the knife to cut", names the task instead).
    tools : tuple of str
        Objects the action is done with (empty: any object). An unnamed object is taken
        from the table only when it is one of these.
    implied_tool : str or None
        The object the action implies when the sentence names none ("drive a nail" ->
        hammer); None where several fit equally (pouring: which container?).
    patients : tuple of str
        Things the action is done *to*, never the object grasped ("nail", "bread",
        "hair"): they tell apart a verb's senses ("brush the crumbs" is sweeping, "brush the
        oil" brushing) and confirm an implied tool.
    places : tuple of str
        Destinations that imply the action after a generic verb ("put the mug on the *hook*"
        is hanging).
    touch_only : Mapping[str, tuple of str]
        Object name -> avoid parts that must not be touched but may be approached (``"*"`` as
        above): hanging keeps the rim untouched (a lip-contact surface) while the hand passes
        beside it; the other avoid parts are kept clear of the whole hand.
    required_parts : Mapping[str, tuple of str]
        Object name -> parts without which the action cannot be done at all (``"*"`` as above):
        a cup is hung by its handle. When none of the part candidates carries such a part's
        cue (the object has none, or it is hidden), the pipeline declines with that reason.
    """

    action: str
    verbs: tuple[str, ...]
    grasp_parts: Mapping[str, tuple[str, ...]]
    avoid_parts: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    approach: Mapping[str, Approach] = field(default_factory=dict)
    preferred_heights: tuple[str, ...] = ()
    rationale: str = ""
    role: ActionRole = "task"
    tools: tuple[str, ...] = ()
    implied_tool: str | None = None
    patients: tuple[str, ...] = ()
    places: tuple[str, ...] = ()
    touch_only: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    required_parts: Mapping[str, tuple[str, ...]] = field(default_factory=dict)

    def fits(self, object_name: str) -> bool:
        """True when the action is done with ``object_name`` (every object fits an action without ``tools``)."""
        return not self.tools or object_name in self.tools

    def parts_for(self, object_name: str,
                  which: Literal["grasp", "avoid", "touch_only", "required"]) -> tuple[str, ...]:
        """The grasp, avoid, touch-only or required parts for ``object_name`` (falling back to ``"*"``)."""
        table = {"grasp": self.grasp_parts, "avoid": self.avoid_parts, "touch_only": self.touch_only,
                 "required": self.required_parts}[which]
        return tuple(table.get(object_name, table.get("*", ())))

    def approach_for(self, object_name: str) -> Approach:
        """The preferred approach for ``object_name`` (falling back to ``"*"``, then ``"any"``)."""
        return self.approach.get(object_name, self.approach.get("*", "any"))


_TOOL_HANDLE_NARROW = {"handle": "narrow end"}


def _objects() -> dict[str, ObjectKnowledge]:
    # Sizes are real-world dimensions, metres: (low, high) of the height one camera sees of the object as it
    # rests on a table (standing; lying flat for tools) and of its footprint's length, each with where the
    # figures come from (catalogue and standard sizes, rounded outwards: the ranges are deliberately wide,
    # they are a cue for choosing among objects, not recognition). None is taken from tograsp's generator.
    rows = [
        # 350-500 ml travel mugs: 150-220 mm tall, 65-90 mm across (drinkware catalogues, e.g. 16 oz tumblers)
        ObjectKnowledge("travel mug", ("tumbler", "travel cup", "commuter mug"), "upright",
                        {"body": "body", "lid": "top", "opening": "top"}, ("body",), (0.13, 0.24), (0.055, 0.10),
                        {"cap": "lid", "sip": "opening", "spout": "opening"}),
        # vacuum flasks: 0.35-0.5 l are 200-260 mm tall and 65-75 mm across, 1-2 l are 280-380 mm tall and
        # 90-115 mm across (vacuum-flask catalogues); wider than an 8 cm gripper stroke from about 1 l on
        ObjectKnowledge("thermos", ("vacuum flask", "flask", "thermos flask", "vacuum bottle", "vacuum jug"), "upright",
                        {"body": "body", "lid": "top", "opening": "top"}, ("body",), (0.18, 0.40), (0.06, 0.12),
                        {"cap": "lid", "stopper": "lid", "cup": "lid", "button": "opening"}),
        # drinks bottles: 250 ml-1.5 l PET 150-340 mm tall, 55-95 mm across; 330 ml beer 220-245 mm,
        # 750 ml wine 290-320 mm x 72-80 mm (bottle standards and beverage packaging specifications). A bottle
        # narrows from its shoulder at 45-80 % of its height up to the neck and cap: the neck is read as its upper
        # body, the body one holds as its lower half.
        ObjectKnowledge("bottle", ("water bottle", "wine bottle", "beer bottle", "plastic bottle", "glass bottle"),
                        "upright", {"body": "lower body", "neck": "upper body", "cap": "top"}, ("body",), (0.14, 0.36),
                        (0.05, 0.10),
                        {"lid": "cap", "top": "cap", "cork": "cap", "mouth": "neck", "opening": "neck",
                         "lip": "neck", "rim": "neck", "spout": "neck", "shoulder": "neck"}),
        # electric jug kettles 1.5-1.7 l: 200-260 mm tall, 200-260 mm with handle and spout; stovetop kettles
        # 150-250 mm tall, 150-230 mm base; teapots 0.5-1.2 l: 110-170 mm tall, 180-260 mm with the spout
        # (small-appliance and teaware catalogues). Its handle is held by the whole hand (7-9 cm broad, ANSUR
        # II), so what one sees of it spans a good share of the body's height; a flat side protrusion is its
        # spout seen side-on (PartsConfig.flat_grip_height), never the handle.
        ObjectKnowledge("kettle", ("teapot", "tea pot", "jug", "pitcher"), "upright",
                        {"handle": "handle-like protrusion", "spout": "spout-like protrusion", "lid": "top",
                         "body": "body", "opening": "top"}, ("handle", "body"), (0.10, 0.30), (0.12, 0.34),
                        label_words={"flat": "spout"}),
        # mugs: 80-120 mm tall, 75-95 mm across, 105-135 mm with the handle (tableware catalogues; an
        # 11 oz mug is about 95 x 82 mm); tall 15-20 oz mugs to 130 mm
        ObjectKnowledge("mug", ("coffee mug", "tea mug"), "upright",
                        {"handle": "handle-like protrusion", "body": "body", "opening": "top"}, ("handle", "body"),
                        (0.07, 0.135), (0.065, 0.15)),
        # teacups 55-80 mm tall, 80-100 mm across; espresso cups 50-65 mm tall, 55-70 mm across; a handle adds
        # 15-30 mm (porcelain catalogues); drinking glasses 80-150 mm tall, 60-90 mm across (glassware)
        ObjectKnowledge("cup", ("teacup", "glass", "espresso cup", "coffee cup"), "upright",
                        {"handle": "handle-like protrusion", "body": "body", "opening": "top"}, ("body", "handle"),
                        (0.045, 0.15), (0.05, 0.14)),
        # packed-goods boxes (tea, spices, medicine, crackers): 40-250 mm on a side; cereal boxes 250-750 g:
        # 250-330 mm tall, 180-260 mm wide, 50-80 mm deep, single-serve 90-150 mm (retail packaging). A cereal
        # box is this row ("the cereal box" is read by its last word): a row of its own would need the word
        # "cereal", which the parser reads as what is scooped wherever it stands.
        ObjectKnowledge("box", ("block", "package", "packet", "parcel"), "upright", {"body": "body", "top": "top"},
                        ("body",), (0.03, 0.35), (0.03, 0.30)),
        # claw hammers 280-340 mm, head 100-130 mm; 8-16 oz hammers from 250 mm (hardware catalogues, e.g.
        # 16 oz claw hammer ~330 mm); lying flat it is as high as its face (22-35 mm) or handle (25-35 mm).
        # The length range starts at 200 mm so that a handle seen without its head (a metal head split off
        # as a separate depth cluster leaves 220-310 mm of handle) still reads as the hammer.
        # Lying on its side, the head spans 75-150 mm across the handle (8 oz heads ~75 mm, mallets to 150 mm).
        ObjectKnowledge("hammer", ("mallet", "claw hammer"), "elongated", {"handle": "narrow end", "head": "wide end"},
                        ("handle",), (0.015, 0.05), (0.20, 0.40), width_m=(0.07, 0.16),
                        # head 75-150 mm across a 25-35 mm handle, which is most of the length: 2.2-6.5
                        taper=(2.2, 6.5)),
        # table knives 210-245 mm, steak knives 220-250 mm, paring knives 170-210 mm, chef's knives 300-360 mm
        # (flatware and cutlery catalogues). Lying flat: blade 1-2.5 mm thick, 15-25 mm wide (chef's 40-50 mm);
        # handle 2-5 mm for stamped steel, 6-10 mm forged, 15-25 mm wood or plastic, 12-25 mm wide.
        # Handle cue: the end away from the blade. Thickness is a weak cue for steel handles (2-5 mm against a
        # 1-2 mm blade is depth-noise level); the blade is at least as wide as the handle on most knives, so
        # the decision is: the handle is the *narrow* end (not every steak knife agrees). The cue below is the
        # part-cue mapping's and stays until its owner changes it: on the generator's own knives (20 seeds,
        # parts.py labels) the handle was "thick" 20 of 25 times, "narrow" 15 of 25.
        ObjectKnowledge("knife", ("blade", "cleaver", "table knife", "kitchen knife", "steak knife"), "elongated",
                        {"handle": "thick end", "blade": "thin end"},
                        ("handle",), (0.002, 0.03), (0.16, 0.37),
                        {"edge": "blade", "tip": "blade", "point": "blade", "head": "blade"}, width_m=(0.012, 0.055),
                        # a table knife's 15-25 mm blade on a 12-25 mm handle (about 1-1.6); a chef's 40-50 mm
                        # heel on a 20-25 mm handle to about 2.2
                        taper=(1.0, 2.2)),
        # dinner forks 180-210 mm, dessert and salad forks 150-180 mm (flatware catalogues). Lying flat the
        # tines curve up 8-15 mm while a stamped-steel handle is 2-5 mm thick: the tines are the *thick* end of a
        # real fork, and its handle is the narrow end (head 20-28 mm across, handle 8-20 mm). On the generator's
        # forks (20 seeds) the handle was "thick" 20 of 27 times but "narrow" only 13 of 27: its handles are as
        # wide as the head, unlike real forks. Decision: the handle is the narrow end (the end away from the
        # tines). Part cues, tune split (parts.py, 45 visible handles): "narrow end" mIoU 0.67, "thick end" 0.60.
        ObjectKnowledge("fork", ("dinner fork", "table fork"), "elongated",
                        {"handle": "narrow end", "tines": "wide end"}, ("handle",),
                        (0.002, 0.03), (0.13, 0.23), {"head": "tines", "tip": "tines", "point": "tines"},
                        width_m=(0.015, 0.03),
                        # a 20-28 mm head on an 8-20 mm handle, which is about 60% of the length: 1.2-3
                        taper=(1.2, 3.0)),
        # dinner spoons 180-210 mm, teaspoons 120-150 mm, serving spoons to 230 mm (flatware catalogues); the
        # bowl (25-45 mm across, 6-14 mm deep) is the wide end whatever the handle's thickness (2-5 mm steel,
        # 7-16 mm plastic or wood). Generator check (20 seeds): handle "narrow" 20 of 20.
        ObjectKnowledge("spoon", ("scoop", "teaspoon", "tablespoon", "dessert spoon"), "elongated",
                        {"handle": "narrow end", "bowl": "wide end"},
                        ("handle",), (0.002, 0.03), (0.11, 0.24), {"head": "bowl", "tip": "bowl"},
                        width_m=(0.02, 0.05),
                        # a 25-45 mm bowl on an 8-20 mm handle, which is about 70% of the length: 1.5-4.5
                        taper=(1.5, 4.5)),
        # pocket combs 120-130 mm, handle combs 180-220 mm, 2-8 mm thick (hairdressing supply catalogues); 20-45 mm
        # across the teeth and spine (teeth 15-35 mm long)
        ObjectKnowledge("comb", (), "elongated", {"grip": "narrow end", "handle": "narrow end", "teeth": "wide end"},
                        ("grip",), (0.002, 0.025), (0.10, 0.23), {"handle": "grip", "spine": "grip"},
                        width_m=(0.018, 0.05),
                        # pocket combs are uniform strips; a handle comb's 10-15 mm grip is under half its
                        # length, so the median section is the teeth's: 1-1.6
                        taper=(1.0, 1.6)),
        # pastry brushes 160-230 mm, 1-2 in paint brushes 180-250 mm, 3 in brushes to 280 mm; heads 25-80 mm
        # wide; handles 10-25 mm thick (kitchenware and decorating catalogues)
        ObjectKnowledge("brush", ("paintbrush", "pastry brush", "basting brush"), "elongated",
                        {"handle": "narrow end", "bristles": "wide end"}, ("handle",), (0.008, 0.035), (0.14, 0.29),
                        {"head": "bristles", "tip": "bristles", "hairs": "bristles"}, width_m=(0.02, 0.085),
                        # a 25-80 mm head on a 10-25 mm handle, which is 60-70% of the length: 1.2-4.5
                        taper=(1.2, 4.5)),
        # cooking pots: stockpots and casseroles 180-280 mm across, 100-200 mm tall, 250-360 mm with their two
        # side handles; saucepans 140-200 mm across, 70-110 mm tall, 300-420 mm with a long handle
        # (cookware catalogues). Wider than any parallel-jaw stroke: a pot is held by a handle.
        ObjectKnowledge("pot", ("cooking pot", "stockpot", "stock pot", "saucepan", "casserole", "soup pot",
                                "dutch oven"), "upright",
                        {"handle": "handle-like", "body": "body", "opening": "top", "lid": "top"}, ("handle",),
                        (0.06, 0.22), (0.14, 0.42), {"rim": "opening", "lug": "handle", "ear": "handle"}),
        # frying pans and skillets 200-300 mm across, 35-60 mm deep, a 170-230 mm handle rising 8-22 deg:
        # 380-530 mm long, up to ~100 mm high at the handle's end (cookware catalogues)
        # Named "frying pan", never plain "pan": "pan" is what oil is brushed on ("brush the pan") and a place,
        # and the parser would take a named known object as the one to grasp.
        ObjectKnowledge("frying pan", ("skillet", "frypan", "saute pan", "wok"), "upright",
                        {"handle": "handle-like", "body": "body", "surface": "inside"}, ("handle",),
                        (0.03, 0.12), (0.20, 0.55), {"inside": "surface", "floor": "surface", "bottom": "surface"}),
        # turners (spatulas) 280-350 mm: handle 130-190 mm, blade 80-130 mm long, 55-100 mm wide, 2-4 mm thick
        # (kitchen-utensil catalogues); the blade is the wide end. Part cues: the handle is also the thick end
        # (10-20 mm against a 2-4 mm blade), and a blade lying flat can vanish into the table's depth, leaving the
        # handle and the narrower neck; tune split (parts.py, 30 handles): "thick end" mIoU 0.91, "narrow end" 0.79.
        ObjectKnowledge("spatula", ("turner", "fish slice", "flipper", "egg turner"), "elongated",
                        {"handle": "thick end", "blade": "thin end"}, ("handle",), (0.008, 0.04), (0.24, 0.38),
                        {"head": "blade", "edge": "blade", "tip": "blade", "face": "blade"}, width_m=(0.045, 0.11),
                        # a 50-100 mm blade on a 15-25 mm handle and neck, about 60% of the length: 2-5
                        taper=(2.0, 5.0)),
        # soup ladles 280-380 mm: handle 200-300 mm, bowl 60-100 mm across, 30-50 mm deep (kitchen-utensil
        # catalogues); lying on its back it is as high as the bowl's rim
        ObjectKnowledge("ladle", ("soup ladle", "dipper"), "elongated", {"handle": "narrow end", "bowl": "wide end"},
                        ("handle",), (0.02, 0.08), (0.22, 0.40), {"head": "bowl", "cup": "bowl", "tip": "bowl"},
                        width_m=(0.05, 0.11),
                        # a 60-100 mm bowl on a 15-25 mm handle, about 75% of the length: 2.5-6
                        taper=(2.5, 6.0)),
        # screwdrivers: standard 150-330 mm (handle 90-120 mm long, 25-40 mm across; blade 75-200 mm, 4-8 mm
        # across); stubby 70-100 mm; precision 100-180 mm with a 10-16 mm handle (hand-tool catalogues)
        ObjectKnowledge("screwdriver", ("screw driver", "flathead", "phillips screwdriver"), "elongated",
                        {"handle": "thick end", "shaft": "narrow end", "tip": "narrow end"}, ("handle",),
                        (0.008, 0.045), (0.07, 0.34), {"grip": "handle", "blade": "shaft", "bit": "tip",
                                                       "point": "tip", "head": "tip"}, width_m=(0.008, 0.045),
                        # a 25-40 mm handle on a 4-8 mm shaft; either may be the median section: 1-8
                        taper=(1.0, 8.0)),
        # gable-top cartons: 0.25 l 65 x 65 x 95-120 mm, 0.5 l 70 x 70 x 160-190 mm, 1 l 70 x 70 x 230-250 mm
        # (liquid-carton formats); the gable top is where it opens and pours
        # Named "carton": "milk" is what is poured, and the parser reads it as pouring wherever it stands.
        ObjectKnowledge("carton", ("milk carton", "juice carton", "milk box", "drink carton"),
                        "upright",
                        {"body": "body", "top": "top"}, ("body",), (0.09, 0.30), (0.05, 0.11),
                        {"spout": "top", "gable": "top", "opening": "top", "lid": "top", "cap": "top"}),
        # drink cans: 330 ml 115 x 66 mm, 250 ml slim 134 x 53 mm, 500 ml 168 x 66 mm; food tins 400 g
        # 110 x 75 mm (beverage-can standard sizes); the lid is where one drinks
        # Named "tin": no name or synonym here may hold the word "can", which is also the modal verb ("can you
        # ..."); the parser reads "can" as this object only where a noun stands (after "the", "a", "my", "that",
        # or right after a verb) and as the modal everywhere else (tograsp.reasoning.parse).
        ObjectKnowledge("tin", ("soda tin", "drinks tin", "drink tin", "food tin", "tin of soda"), "upright",
                        {"body": "body", "top": "top"}, ("body",), (0.08, 0.18), (0.05, 0.11),
                        {"lid": "top", "opening": "top", "rim": "top", "tab": "top", "mouth": "top"}),
        # Not rows here: lemons (55-80 mm long, 45-60 mm across, produce size grades) and bread (rolls 70-120 mm
        # across, 40-70 mm high; loaves 200-300 mm long, bakery formats). Both words are what a task is done
        # *to* ("cut the bread", "slice the lemon": patients of cutting and brushing), and the parser takes a
        # named known object as the one to grasp, so a row would make it grasp the bread instead of the knife.
        # robosuite's assembly nuts (NutAssembly task, objects/round-nut.xml and square-nut.xml in robosuite
        # 1.5.2): a ring about 100-110 mm across with a 50 mm handle bar, 20 mm thick, lying flat; the ring
        # goes over a peg, the handle is what one holds. It lies flat (20 mm high, ~140 mm long): a flat object
        # with a wide end (the ring) and a narrow one (the 30 mm handle bar).
        ObjectKnowledge("nut", ("round nut", "square nut", "hex nut", "ring nut"), "elongated",
                        {"handle": "narrow end", "ring": "wide end"}, ("handle",), (0.01, 0.04), (0.08, 0.18),
                        {"hole": "ring", "bar": "handle", "grip": "handle"}),
    ]
    return {row.name: row for row in rows}


def _actions() -> dict[str, ActionKnowledge]:
    containers = ("kettle", "travel mug", "mug", "cup", "thermos", "bottle", "pot", "carton", "tin")
    rows = [
        # A full kettle is poured by its handle: its body is hot (kettle manuals: "do not touch hot surfaces,
        # use the handle"; IEC 60335-2-15 is the standard for appliances heating liquids) and the spout must
        # stay free, so without its handle in view the pour is declined, not done by the body.
        ActionKnowledge("pour", ("pour", "pouring", "empty", "serve"),
                        grasp_parts={"kettle": ("handle",), "mug": ("handle", "body"), "cup": ("handle", "body"),
                                     "pot": ("handle",), "*": ("body",)},
                        avoid_parts={"kettle": ("spout", "lid"), "bottle": ("neck", "cap"), "carton": ("top",),
                                     "tin": ("top",), "*": ("opening", "lid")},
                        approach={"kettle": "any", "mug": "any", "cup": "any", "pot": "any", "*": "side"},
                        preferred_heights=("middle", "lower"),
                        rationale="pouring needs the opening (or spout) clear: take the container from the side, "
                                  "below its top, or by its handle",
                        tools=containers, required_parts={"kettle": ("handle",)},
                        patients=("water", "tea", "coffee", "milk", "juice", "soup", "wine", "beer", "liquid",
                                  "drink", "contents", "broth", "cocoa", "chocolate", "lemonade")),
        ActionKnowledge("hammer", ("hammer", "hit", "beat", "pound", "nail", "strike", "knock"),
                        grasp_parts={"*": ("handle",)}, avoid_parts={"*": ("head",)},
                        rationale="the head strikes, so the hand takes the handle",
                        tools=("hammer",), implied_tool="hammer",
                        patients=("nail", "peg", "tack", "stake", "pin", "rivet", "wedge", "post")),
        ActionKnowledge("sweep", ("sweep", "wipe", "push"), grasp_parts={"hammer": ("head",), "*": ("handle",)},
                        rationale="sweeping with a hammer across the table: holding the head gives the largest "
                                  "contact area (Hi-RAGrasp); other tools are held by the handle",
                        tools=("hammer", "brush"),
                        patients=("crumb", "dust", "dirt", "debris", "mess", "table", "floor", "counter", "crumbs",
                                  "leaves", "sand", "spill")),
        ActionKnowledge("cut", ("cut", "slice", "chop", "carve"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("blade",)}, rationale="the blade cuts, so it must stay free",
                        tools=("knife",), implied_tool="knife",
                        patients=("bread", "loaf", "cake", "cheese", "onion", "apple", "tomato", "meat", "roast",
                                  "sandwich", "carrot", "vegetable", "butter", "fruit", "pizza", "cucumber", "pie",
                                  "rope", "string", "steak", "ham", "melon", "lemon", "orange", "potato")),
        ActionKnowledge("poke", ("poke", "stab", "pierce", "spear"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("tines",)}, rationale="the tines pierce, so they must stay free",
                        tools=("fork",), implied_tool="fork",
                        patients=("food", "potato", "sausage", "meat", "steak", "chicken", "cake", "pastry",
                                  "mushroom", "dumpling", "vegetable", "hole", "olive", "salad", "fruit", "dough",
                                  "tomato", "pea", "bean")),
        ActionKnowledge("scoop", ("scoop", "stir", "spoon"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("bowl",)}, rationale="the bowl holds what is scooped",
                        tools=("spoon", "ladle", "cup", "mug"), implied_tool="spoon",
                        patients=("sugar", "flour", "rice", "ice", "cream", "bean", "soup", "porridge", "salt",
                                  "yogurt", "yoghurt", "honey", "cereal", "oat", "powder", "jam", "sauce", "coffee",
                                  "tea", "batter", "dough", "custard", "stew")),
        ActionKnowledge("comb", ("comb", "groom"), grasp_parts={"*": ("grip",)}, avoid_parts={"*": ("teeth",)},
                        rationale="the teeth go through the hair", tools=("comb",), implied_tool="comb",
                        patients=("hair", "beard", "fur", "wig", "mane", "moustache", "mustache", "fringe",
                                  "bangs")),
        ActionKnowledge("brush", ("brush", "paint", "baste", "spread"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("bristles",)}, rationale="the bristles carry the oil",
                        tools=("brush",), implied_tool="brush",
                        patients=("oil", "butter", "egg", "glaze", "sauce", "marinade", "pan", "tray", "pastry",
                                  "dough", "chicken", "bread", "crust", "pie", "bun", "toast", "honey", "syrup",
                                  "grill", "wash")),
        ActionKnowledge("fry", ("fry", "saute", "sear", "frying"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("surface",)},
                        rationale="the food cooks on the pan's surface, so the hand takes the handle",
                        tools=("frying pan",), implied_tool="frying pan",
                        patients=("egg", "eggs", "omelette", "pancake", "bacon", "onion", "steak", "fish",
                                  "sausage", "potato", "mushroom", "vegetable", "chicken", "meat", "tofu")),
        ActionKnowledge("flip", ("flip",), grasp_parts={"*": ("handle",)}, avoid_parts={"*": ("blade",)},
                        rationale="the blade slides under the food, so the hand takes the handle",
                        tools=("spatula",), implied_tool="spatula",
                        patients=("pancake", "egg", "omelette", "burger", "patty", "crepe", "fish", "steak",
                                  "toast", "fritter", "tortilla")),
        ActionKnowledge("screw", ("screw", "unscrew", "tighten", "loosen"), grasp_parts={"*": ("handle",)},
                        avoid_parts={"*": ("tip",)}, rationale="the tip turns the screw, so the hand takes the handle",
                        tools=("screwdriver",), implied_tool="screwdriver",
                        patients=("screw", "screws", "bolt", "hinge", "panel", "plate", "cover")),
        # Hanging puts away clean tableware: the handle goes on the hook, and the rim is a lip-contact surface
        # that is not to be touched (FDA Food Code 4-904.11: tableware is handled so that its food- and
        # lip-contact surfaces are not contaminated). The hand takes the body from the side, below the rim.
        ActionKnowledge("hang", ("hang", "hook"), grasp_parts={"*": ("body",)},
                        avoid_parts={"*": ("handle", "opening")}, approach={"*": "side"},
                        rationale="the handle goes on the hook and the rim is where one drinks, so the hand takes "
                                  "the body from the side, below the rim",
                        tools=("cup", "mug", "kettle", "pot", "frying pan"),
                        places=("hook", "rack", "peg", "holder", "tree", "rail"), touch_only={"*": ("opening",)},
                        required_parts={"*": ("handle",)}),
        ActionKnowledge("hand over", ("hand", "give", "pass", "handover", "bring"),
                        grasp_parts={"screwdriver": ("shaft",), "*": ("head", "body")},
                        avoid_parts={"kettle": ("handle", "spout", "lid"), "bottle": ("neck", "cap"),
                                     "tin": ("top",), "carton": ("top",), "screwdriver": ("handle", "tip"),
                                     "*": ("handle", "opening")},
                        approach={"travel mug": "side", "mug": "side", "cup": "side", "kettle": "side", "*": "any"},
                        rationale="the receiver takes the handle; a container's opening stays clear",
                        role="transfer"),
        ActionKnowledge("pick", ("pick", "grasp", "grab", "take", "lift", "hold", "move", "place", "put"),
                        grasp_parts={}, rationale="no task constraint: any stable grasp", role="generic"),
    ]
    return {row.action: row for row in rows}


#: Canonical object name -> knowledge.
OBJECTS: Mapping[str, ObjectKnowledge] = _objects()
#: Canonical action -> knowledge.
ACTIONS: Mapping[str, ActionKnowledge] = _actions()

#: Catalogue mass ranges (low, high), kilograms, of each object empty, rounded outwards (the hold model clips its
#: estimate to them, :mod:`tograsp.grasping.hold`). Sources: retail and catalogue listings of each kind -- 16 oz
#: claw hammers 0.55-0.75 kg, 8 oz to 0.35, 20-24 oz framing hammers to 1 kg; 11 oz ceramic mugs 0.28-0.40 kg;
#: 350-500 ml stainless tumblers 0.25-0.45 kg; stovetop and electric kettles 0.6-1.6 kg; porcelain teacups
#: 0.10-0.25 kg, espresso cups 0.08-0.15; stainless table knives 0.05-0.12, chef's knives to 0.3; forks and
#: spoons 0.02-0.09; combs 0.01-0.04; pastry and paint brushes 0.02-0.15; saucepans and stockpots 0.8-4; frying
#: pans 0.5-3; turners 0.05-0.2; ladles 0.08-0.3; screwdrivers 0.03-0.3; vacuum flasks 0.3-1.2. Packaged goods
#: (box, carton, tin, bottle) range from empty to full.
MASS_KG: Mapping[str, tuple[float, float]] = {
    "hammer": (0.2, 1.0), "mug": (0.2, 0.55), "travel mug": (0.15, 0.5), "kettle": (0.5, 1.8), "cup": (0.06, 0.4),
    "knife": (0.03, 0.3), "fork": (0.015, 0.1), "spoon": (0.01, 0.1), "comb": (0.005, 0.05), "brush": (0.015, 0.2),
    "pot": (0.6, 4.0), "frying pan": (0.4, 3.0), "spatula": (0.04, 0.25), "ladle": (0.06, 0.35),
    "screwdriver": (0.02, 0.35), "thermos": (0.25, 1.3), "box": (0.02, 1.2), "carton": (0.02, 1.2),
    "tin": (0.01, 0.5), "bottle": (0.02, 1.7),
}
#: Density of solid parts no row below names: between wood (500-750 kg/m3) and plastics (900-1400 kg/m3)
#: (engineering material tables).
SOLID_DENSITY_KG_M3 = 800.0
#: Effective density of an empty vessel's body, its mass over its outer volume: an 11 oz mug 0.33 kg in about
#: 0.5 l (660), a 16 oz tumbler 0.35 kg in 0.8 l (440), a kettle 1 kg in 2.5 l (400) (the catalogue masses
#: above over catalogue dimensions); 500 for every upright container.
HOLLOW_DENSITY_KG_M3 = 500.0
#: (object, part) -> density, kg/m3, of parts made of metal on most real objects: carbon steel 7850 (hammer heads,
#: screwdriver shafts), stainless steel 7900-8000 (blades, forks and spoons whole, ladle bowls, turner blades)
#: (engineering material tables).
PART_DENSITIES: Mapping[tuple[str, str], float] = {
    ("hammer", "head"): 7850.0, ("screwdriver", "shaft"): 7850.0, ("screwdriver", "tip"): 7850.0,
    ("knife", "blade"): 7900.0, ("fork", "tines"): 7900.0, ("fork", "handle"): 7900.0, ("spoon", "bowl"): 7900.0,
    ("spoon", "handle"): 7900.0, ("ladle", "bowl"): 7900.0, ("spatula", "blade"): 7900.0,
}

#: General words for parts -> the part names they may mean, tried in order against the object's
#: parts (an object's own :attr:`ObjectKnowledge.part_words` are tried first).
PART_WORDS: Mapping[str, tuple[str, ...]] = {
    "handle": ("handle", "grip"), "grip": ("grip", "handle"), "shaft": ("handle", "grip"),
    "body": ("body",), "side": ("body",), "middle": ("body",), "outside": ("body",), "base": ("body",),
    "lid": ("lid",), "cap": ("lid",), "top": ("top", "lid", "opening"),
    "opening": ("opening",), "rim": ("opening",), "mouth": ("opening",), "lip": ("opening",), "brim": ("opening",),
    "spout": ("spout",), "nozzle": ("spout",), "head": ("head",), "face": ("head",),
    "blade": ("blade",), "edge": ("blade",), "tines": ("tines",), "prongs": ("tines",), "prong": ("tines",),
    "points": ("tines", "blade"), "tip": ("tines", "blade"), "bowl": ("bowl",), "teeth": ("teeth",),
    "tooth": ("teeth",), "bristles": ("bristles",), "bristle": ("bristles",),
}

#: Landmarks and surfaces of a kitchen table scene: never the object to grasp, never unknown
#: (an unknown word in the object's place makes the parser decline).
PLACES: frozenset[str] = frozenset({
    "table", "sink", "rack", "hook", "holder", "counter", "countertop", "shelf", "board", "plank", "wall", "floor",
    "plate", "tray", "pan", "drawer", "cupboard", "cabinet", "stand", "tree", "bin", "basket", "dishwasher", "peg",
    "rail", "left", "right", "side", "hand", "hands", "finger", "fingers", "gripper", "room", "kitchen", "stove",
    "bowl", "saucer", "half", "piece", "bit", "lot", "care", "surface", "place", "oven", "fridge",
})

#: Near-synonyms of the knowledge's verbs, used by the offline similarity of the parser
#: (:func:`tograsp.reasoning.parse.offline_similarity`): word -> canonical verbs it may mean. A
#: word can mean several ("brush": brushing oil, or sweeping crumbs); the patient decides.
#: Written from ordinary English usage for the actions above, not from any evaluation data.
VERB_SYNONYMS: Mapping[str, tuple[str, ...]] = {
    # pour
    "tip": ("pour",), "decant": ("pour",), "fill": ("pour",), "drain": ("pour",), "dispense": ("pour",),
    "tilt": ("pour",), "splash": ("pour",), "refill": ("pour",), "top": ("pour",),
    # hammer
    "drive": ("hammer",), "tap": ("hammer",), "bang": ("hammer",), "whack": ("hammer",), "bash": ("hammer",),
    "thump": ("hammer",), "smack": ("hammer",), "tack": ("hammer",), "peg": ("hammer",),
    # sweep
    "drag": ("sweep",), "clear": ("sweep",), "scrape": ("sweep",), "brush": ("sweep",), "shove": ("sweep",),
    "slide": ("sweep",), "dust": ("sweep",),
    # cut
    "dice": ("cut",), "mince": ("cut",), "trim": ("cut",), "halve": ("cut",), "split": ("cut",),
    "cube": ("cut",), "quarter": ("cut",), "saw": ("cut",), "shred": ("cut",), "julienne": ("cut",),
    # poke
    "prick": ("poke",), "skewer": ("poke",), "jab": ("poke",), "prod": ("poke",), "impale": ("poke",),
    "puncture": ("poke",),
    # scoop
    "ladle": ("scoop",), "dish": ("scoop",), "dig": ("scoop",), "mix": ("scoop",), "spoon": ("scoop",),
    "measure": ("scoop",), "portion": ("scoop",), "dollop": ("scoop",), "serve": ("scoop",),
    # comb
    "untangle": ("comb",), "detangle": ("comb",),
    # brush
    "glaze": ("brush",), "coat": ("brush",), "grease": ("brush",), "oil": ("brush",), "butter": ("brush",),
    "dab": ("brush",), "smear": ("brush",), "apply": ("brush",), "varnish": ("brush",),
    # hang
    "mount": ("hang",), "suspend": ("hang",),
    # hand over
    "fetch": ("hand",), "offer": ("hand",), "deliver": ("hand",), "return": ("hand",),
    # pick
    "get": ("pick",), "raise": ("pick",), "carry": ("pick",), "collect": ("pick",), "seize": ("pick",),
    "grip": ("pick",), "clutch": ("pick",), "remove": ("pick",), "set": ("pick",), "bring": ("hand",),
}


_DETERMINERS = frozenset({"the", "a", "an", "this", "that", "these", "those", "my", "your", "its", "his", "her",
                          "their", "our", "some", "each", "every"})


@dataclass(frozen=True)
class _Mention:
    start: int
    end: int
    obj: ObjectKnowledge
    name_length: int
    after_determiner: bool


def _words(text: str) -> list[str]:
    if not isinstance(text, str):
        raise InputError(describe("text", "a string", type(text).__name__))
    return re.findall(r"[a-z]+", text.lower().replace("'s", ""))


def _forms(name: str) -> set[str]:
    forms = {name, name + "s", name + "es"}
    if name.endswith("fe"):
        forms.add(name[:-2] + "ves")  # knife -> knives
    return forms


def _is_verb(word: str) -> bool:
    return any(word in action.verbs for action in ACTIONS.values())


def _mentions(words: list[str]) -> list[_Mention]:
    found = []
    for obj in OBJECTS.values():
        for name in (obj.name, *obj.aliases):
            tokens = name.split()
            for last in _forms(tokens[-1]):
                pattern = tokens[:-1] + [last]
                for i in range(len(words) - len(pattern) + 1):
                    if words[i: i + len(pattern)] == pattern:
                        found.append(_Mention(i, i + len(pattern), obj, len(name),
                                              i > 0 and words[i - 1] in _DETERMINERS))
    return found


def _nouns(mentions: list[_Mention]) -> list[_Mention]:
    """Mentions read as nouns: after a determiner, or not a task verb ("hammer the nail" is a verb)."""
    return [m for m in mentions if m.after_determiner or m.end - m.start > 1 or not _is_verb(m.obj.name)]


def _target(words: list[str]) -> _Mention | None:
    mentions = _mentions(words)
    pool = [m for m in _nouns(mentions) if m.after_determiner] or _nouns(mentions) or mentions
    if not pool:
        return None
    return max(pool, key=lambda m: (m.name_length, -m.start))


def find_object(text: str) -> ObjectKnowledge | None:
    """The known object named in ``text``, or None.

    Words that are both a task verb and an object ("hammer", "brush", "comb",
    "scoop") are read as the object after a determiner ("use *the* hammer") and as the
    verb otherwise ("hammer a nail"). Among the nouns the longest name wins ("travel
    mug" before "mug"), then the first.
    """
    target = _target(_words(text))
    return None if target is None else target.obj


def find_action(text: str) -> ActionKnowledge | None:
    """The first known task verb in ``text`` (in word order) that is not part of an object's name, or None.

    A word after a determiner is a noun, never the verb ("use the brush to pour" is
    pouring). The generic "pick" verbs only count when no task verb appears ("grasp the
    hammer to beat the nail" is hammering).
    """
    words = _words(text)
    taken: set[int] = set()
    target = _target(words)
    for mention in _mentions(words):
        if mention.after_determiner or mention == target:
            taken.update(range(mention.start, mention.end))
    free = [(i, w) for i, w in enumerate(words) if i not in taken and not (i > 0 and words[i - 1] in _DETERMINERS)]
    generic = ACTIONS["pick"]
    for _, word in free:
        for action in ACTIONS.values():
            if action is not generic and word in action.verbs:
                return action
    for _, word in free:
        if word in generic.verbs:
            return generic
    return None


def part_named(object_name: str, word: str) -> str | None:
    """The part of ``object_name`` that ``word`` names ("rim" of a cup -> ``"opening"``), or None.

    The object's own :attr:`ObjectKnowledge.part_words` are tried first, then
    :data:`PART_WORDS` (a word names the first of its parts the object has), then the part
    names themselves; plurals ("handles") are accepted.
    """
    obj = OBJECTS.get(object_name)
    if obj is None or not isinstance(word, str):
        return None
    for form in (word, word[:-1] if word.endswith("s") else word, word[:-2] if word.endswith("es") else word):
        own = obj.part_words.get(form)
        if own is not None and own in obj.part_cues:
            return own
        for part in PART_WORDS.get(form, ()):
            if part in obj.part_cues:
                return part
        if form in obj.part_cues:
            return form
    return None


def touch_only_parts(action: str, object_name: str) -> tuple[str, ...]:
    """The parts ``action`` keeps untouched on ``object_name`` but lets the hand pass near (empty if unknown)."""
    known = ACTIONS.get(action)
    return () if known is None else known.parts_for(object_name, "touch_only")


def only_untouched(action: str, object_name: str, tops: Sequence[str]) -> bool:
    """True when ``tops`` (avoided parts at the object's top) are all only kept untouched by ``action`` (none: False).

    A top kept only untouched (hanging's rim) lets the hand pass beside it; any other kept top
    must stay clear of the whole hand.
    """
    touch_only = touch_only_parts(action, object_name)
    return bool(tops) and all(part in touch_only for part in tops)


def touch_only_cues(action: str, object_name: str) -> tuple[str, ...]:
    """Cue labels of :func:`touch_only_parts` (the labels the geometric part candidates carry)."""
    cues = (part_cue(object_name, part) for part in touch_only_parts(action, object_name))
    return tuple(cue for cue in cues if cue is not None)


def part_cue(object_name: str, part: str) -> str | None:
    """The geometric cue label of ``part`` of ``object_name``, or None when unknown."""
    obj = OBJECTS.get(object_name)
    return None if obj is None else obj.part_cues.get(part)


def label_matches(label: str, cue: str) -> bool:
    """True when ``label`` contains every word of ``cue`` (``"thick end"`` matches ``"narrow thick end"``)."""
    words = label.lower().split()
    return all(word in words for word in cue.lower().split())


def label_is_part(object_name: str, part: str, label: str) -> bool:
    """True when a part candidate labelled ``label`` is ``part`` of ``object_name``.

    A label carrying one of the object's :attr:`ObjectKnowledge.label_words` is that word's
    part only; any other label is the part when it contains every word of the part's cue
    (``"handle-like protrusion"`` matches ``"paired handle-like protrusion"``). Unknown
    objects and parts without a cue match nothing.
    """
    obj = OBJECTS.get(object_name)
    if obj is None:
        return False
    named = label_word_part(object_name, label)
    if named is not None:
        return named == part
    cue = obj.part_cues.get(part)
    return cue is not None and label_matches(label, cue)


def label_word_part(object_name: str, label: str) -> str | None:
    """The part that one of the object's :attr:`ObjectKnowledge.label_words` in ``label`` names, or None."""
    obj = OBJECTS.get(object_name)
    if obj is None:
        return None
    words = label.lower().split()
    return next((part for word, part in obj.label_words.items() if word in words), None)
