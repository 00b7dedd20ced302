"""Geometric part candidates of one object from its depth points (offline, no learned model).

The object's valid points are lifted to the base frame (z up, heights above the table)
and read with **scale-free tests**: ratios of the object's own measurements, change
points of its profiles and the topology of what sticks out of it, never absolute sizes.
The only lengths are the sensor's, measured on the object itself: the spacing of its
points and its depth noise (the robust spread of the depth's second difference). Every
threshold is a :class:`PartsConfig` field that cites a real-world source or what was
measured on the generators' tune split.

Tool or container (:func:`read_shape`, :class:`ShapeReading`)
    * **flatness** = height / footprint length (5th-95th percentile extent along the
      footprint's principal axis). A tool lies flat: its height is a small fraction of
      its length, whatever its size or its footprint's width (a short hammer's head makes
      its footprint nearly square);
    * **tall share** = the share of the GHS slices along that axis (Hi-RAGrasp 2.3) that
      are at least half as tall as the object: a standing body is tall along most of
      its footprint, a tool with a tall end (a hammer's head standing up) only at one end;
    * **opening** (see below): a flat object whose footprint is mostly a container
      opening (a frying pan) is a container, not a tool.

    ``"upright"`` when the object is not flat and tall along most of its footprint, or
    flat but an opening spans at least ``opening_span`` of it; ``"elongated"`` otherwise.

Elongated objects (tools)
    The GHS slices are split in two where their cross-section (log width across the
    axis, log height) changes most (one least-squares change point): a hammer's head from
    its handle, a knife's blade from its handle. The ends are tagged by comparing them:
    ``"wide"``/``"narrow"``, ``"thick"``/``"thin"`` (labels such as ``"narrow thick end"``).

Upright objects (containers)
    * **body top**: scanning height bands from the top down, the first band whose points
      are thick across in plan (a section, not a bar or a knob over it);
    * **body section**: a circle (RANSAC) or a rectangle (the bounding box, along an edge
      of the hull, whose outline most wall points lie on), whichever fits more of the
      middle band (the plan's outline when the view from above hides the side walls);
      scaled per height band it is the body's outer wall, so tapers, shoulders and a
      box's corners are body, not protrusions;
    * **top arch**: points above the top that are thin in plan and span a good part of
      the body's diameter (a bail handle), ``"arched handle-like protrusion"``, not
      ``"top"`` (which the reasoner keeps free as the lid); compact ones (a knob, a
      bottle's neck and cap) belong to the top;
    * **top**: the body's points from where its section steps in below the top (a lid
      narrower than the body) or ``top_band_fraction`` below it, and the compact
      structures over it; tagged ``"open"`` or ``"closed"``;
    * **opening**: points inside the rim lower than the rim: a point below the top band
      whose camera ray crosses the top's plane inside the rim (the plan hull of the top
      band, shrunk) is seen *through* the top, which a closed top would hide (the far
      inner wall of a mug seen over its near rim, a pan's floor). An open container's
      floor seen so is the ``"inside"`` candidate (no grip there: a pan's cooking
      surface); its inner wall stays body (a rim grasp holds the wall);
    * **protrusions**: points beyond the wall by a share of its radius, grown back to the
      wall over connected points (pieces split by dropout merged); per group, its
      topology: a **loop** meets the body above and below its outer part (a mug's or a
      kettle's side handle); a **spout** rises: its outer part is higher than where it
      meets the body by a good share of its reach, or gently up to an outlet near the top,
      and not above the top (``"spout-like protrusion"``); anything else that reaches out
      is a grip (``"handle-like protrusion"``: a pan's long handle, a pot's lug), ``"flat"``
      when its height span is a small share of the body's (``"flat handle-like protrusion"``:
      a pot's lug, and also a kettle's spout seen side-on, which the knowledge tells apart
      by the object); the only
      two handle-like protrusions of a body, opposite and alike, are a pair
      (``"paired handle-like protrusion"``, a pot's two side handles); a group as tall as
      the body that reaches out evenly all the way is a body edge, and one that barely
      reaches out a bump: both stay body;
    * the rest of the body: ``"lower body"`` and ``"upper body"`` (split at
      ``body_split_fraction`` of the body's top).

These are cues, not recognition: which cue is which part of which object is the
reasoner's knowledge (:mod:`tograsp.reasoning.knowledge`), matched word by word
(``"handle-like protrusion"`` finds a loop, a grip, a pair and an arch). Masks hold the
pixels of valid depth only.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import ConfigError, InputError, describe
from tograsp.core.geometry import transform_points
from tograsp.core.observation import Observation
from tograsp.core.records import Candidates

__all__ = ["GeometricPartProposer", "PartsConfig", "PartCue", "GeometricParts", "ObjectGeometry", "ShapeReading",
           "measure_object", "read_shape", "geometric_parts", "clear_of", "BAND_CUES"]

Shape = Literal["elongated", "upright"]

#: Cue labels of candidates that are height bands of an upright body (its lower and upper halves, its top, the
#: inside seen through its opening), wider than the part a task names: a "top" band holds a lid and the wall
#: below it. Every other candidate (a protrusion, an arch, a tool's segment) is the part itself.
BAND_CUES: tuple[str, ...] = ("lower body", "upper body", "top", "inside")


#: The float settings of :class:`PartsConfig` for which 0 is meaningful (every other one must be > 0).
_MAY_BE_ZERO = frozenset({"taper_height_tolerance"})


@dataclass(frozen=True)
class PartsConfig:
    """Settings of the geometric part cues; every threshold is a ratio (see the module docstring).

    Where a field says "tune split", it was measured on the generators' tune split
    (``tograsp.sim.objects``, ``split="tune"``, seeds 0-59, the angled camera unless said)
    and objects built from primitives in the tests, never on the test split.

    Attributes
    ----------
    standing_flatness : float
        Height / footprint length at or above which an object is not flat (it may stand).
        Real-world: a 250-340 mm hammer lying on its 22-34 mm face (ASME B107.41 catalogue
        sizes) is at most 0.14, cutlery under 0.1. Tune split: tools measured 0.05-0.41
        (0.3-0.41: screwdrivers whose thin steel shaft the depth lost, leaving the lying
        handle), closed standing containers 1.07 and more (teacups, open, 0.68), pots with
        side handles 0.49-0.75; frying pans (0.19-0.33) are decided by their opening.
    tall_share : float
        Least share of the profile slices at least half as tall as the object for an object
        that is not flat to stand; fewer: a tool with one tall end. Tune split: every
        standing container measured 1.0. Real-world: a hammer standing on the long axis of
        its head is tall along the head's 22-34 mm of its 250-340 mm (under 0.15).
    opening_span : float
        Least extent of what is seen through an opening (along the footprint's axis) /
        footprint length for a flat object to be a container. Tune split: frying pans
        measured 0.38-0.61; ladles, whose bowl is open, at most 0.2; hammers at most 0.23.
    slices : int
        GHS slices along the footprint's principal axis (Hi-RAGrasp 2.3) for the tall share
        and the tool's change point: 12 slices of a 250-340 mm hammer are 21-28 mm, about its
        head's face (ASME B107.41 catalogue sizes), so the head fills one or two.
    min_end_slices : int
        Fewest slices an end candidate covers.
    max_taper_slices : int
        Most slices at each end of a tool left out of the change-point fit where the tool tapers
        there (each narrower than the slice inside it and no taller: a blade's point, a rounded
        butt); they still belong to their end. 0 fits every slice. A stated design choice, not
        fitted: a knife's point narrows over its last few centimetres, one or two of the 12
        slices of a 200-340 mm knife.
    taper_height_tolerance : float
        A tool's end slice counts as tapering (left out of the change-point fit, see
        ``max_taper_slices``) when it is narrower than the slice inside it and no taller than
        that slice plus this many standard deviations of the depth noise measured on the
        object: a flat steel blade's point measures as high as the blade give or take the
        noise, and a point measured 0.1 mm higher was once fitted as an end of its own. Chosen
        on the tune split (60 thin-handled and 30 thick-handled knives, the parts stage alone,
        both ends on the right part): 0 -> 55/60 and 25/30, 1 -> 57/60 and 25/30, 2 -> 57/60
        and 25/30; 1 kept. The cut task, tune seeds 0-59: 51 -> 55/60 task-valid; the robosuite
        development set 127 -> 126/160 (a round nut's ring narrows at its far end like a point,
        and one split moved into the ring).
    section_tolerance : float
        Distance from the body's section model (circle or rectangle), as a share of the
        middle band's minor extent in plan (about the visible depth of the body, whatever
        sticks out sideways), within which a point fits it; at least ``noise_sigmas`` depth
        noise deviations. Tune split: with 0.06 (2-4 mm) the fit kept a median 88-100 % of
        the middle band (69 % at worst, a kettle whose handle and spout crowd the band).
    side_view_share : float
        The section is fitted to the middle band (20-70 % of the body's top height) when it
        holds at least this share of the points, else to the plan's outline (a view from
        above hides the side walls). Tune split: the angled camera put 13-65 % of a
        container's points there (a frying pan the fewest); the overhead camera at most 4 %
        of a closed container's.
    height_bands : int
        Height bands for the body's top and its per-height radius: 24 bands of a 150-190 mm
        travel mug put its 18-28 mm lid (tune ranges, tograsp.sim.objects) in 2-4 bands.
    thick_section : float
        Least thickness (minor extent in plan) of a height band's points, as a share of the
        median thickness of the bands of the object's lower half, for the band to be the
        body (a section) rather than a bar or a knob over it; the highest such band is the
        body's top. Real-world: a kettle's bail grip is 16-28 mm thick and a lid knob about
        22 mm (catalogue sizes, tograsp.sim.objects) where one view of a 120-230 mm body is
        40-80 mm deep: 0.2-0.7 of it; a lid or rim seen from above is thicker than the
        body's half ring.
    arch_span : float
        Least plan extent, as a share of the body's diameter, of a thin structure above the
        top for it to be a top arch (a bail handle); smaller ones (a knob) belong to the top.
        Real-world: a stovetop kettle's bail spans half the lid or more; a lid knob is
        0.1-0.2 of the diameter.
    arch_thinness : float
        Largest minor / major plan extent of a top arch (a bar, not a neck or a knob).
        Real-world: a 16-28 mm grip over a 80-140 mm span is 0.1-0.35; a round neck or knob
        seen from one side is 0.5-1.
    top_band_fraction : float
        Depth of the ``"top"`` below the body's top, as a share of its height, where the
        section does not step in (see ``lid_step``). Real-world (tune ranges,
        tograsp.sim.objects): travel-mug lids are 18-28 mm of 150-190 mm (9-19 %), mug rims
        7-9 % of the height.
    lid_step : float
        Where the body's section steps in going up by at least this share (a lid or a neck
        narrower than the body under it) within ``lid_depth`` of the top, the ``"top"``
        starts there. Tune split: kettles measured steps of 0.10-0.33 there (5 % under 0.14),
        bottles 0.19-0.29 (the neck), straight bodies (mugs, cups, pots, pans, boxes, travel
        mugs) at most 0.063, thermoses 0.09.
    lid_depth : float
        Deepest a lid step is looked for, as a share of the body's top height. Real-world:
        travel-mug lids are 15-35 mm of 140-215 mm, thermos cups 40-80 mm of 220-370 mm
        (tograsp.sim.objects): at most 0.3.
    body_split_fraction : float
        The body (below the top) is split at this share of the body's top height into
        ``"lower body"`` and ``"upper body"``, the halves a side grasp below the top prefers.
    floor_height : float
        Points seen through the top (an open container's inside) lower than this share of
        the body's top are its floor, the ``"inside"`` candidate (no grip there; a pan's
        cooking surface); higher ones are its inner wall and stay body (a rim grasp holds
        the wall). Tune split: pan floors measured at most 0.16 of the rim's height, a
        teacup's 0.12-0.26, the inner walls of mugs seen from the angled camera 0.37 and more.
    protrusion_reach : float
        A point beyond the body's wall by more than this share of the body's mean radius
        seeds a protrusion. Real-world: mug handles protrude 15-46 mm from 34-49 mm-radius
        mugs (0.3-1.1), pot side handles 25-45 mm from 90-140 mm (0.18-0.5)
        (tograsp.sim.objects' catalogue ranges); the seeds only need to be under them.
    protrusion_grow : float
        Seeds grow over connected points beyond the wall by more than this share of the mean
        radius, to the handle's roots. Real-world: a quarter of the least handle reach above
        (0.18 / 4, rounded down).
    min_reach : float
        A group whose 95th-percentile reach is below this share of the mean radius is a bump
        of the body. Tune split: handles and spouts measured 0.25 and more (pot lugs the
        least), groups on kettle shoulders and pan rims 0.07-0.28 (95 % under 0.21).
    edge_height : float
        A group spanning at least this share of the body's top height that reaches as far
        out at every height (see ``edge_evenness``) is an edge of the body. Real-world: mug
        handles span 45-80 % of the height (retail photographs, tograsp.sim.objects); an
        edge spans all of it.
    edge_evenness : float
        Least (smallest / largest) reach over six height bands of such a group for it to be
        an edge: a loop's reach falls towards its roots. Tune split: the tall groups found
        (pan handles rising over the rim) measured at most 0.28.
    spout_rise : float
        A group whose outer quarter is higher than its inner quarter (its roots) by at least
        this share of their radial distance rises steeply: a spout (its axis at least
        atan(0.5) = 27 degrees above horizontal). Real-world: kettle spouts leave the body
        35-75 degrees from vertical (rise / run 0.27-1.4, tograsp.sim.objects). Tune split:
        handles seen in part (not as loops) measured up to 0.42.
    spout_gentle_rise : float
        ... or rises by this share and ends at the height of an outlet (see
        ``spout_outlet_height``): a short jug spout. Tune split: jug spouts measured
        0.08-0.48 (most over 0.15), pot lugs under 0.1.
    spout_outlet_height : float
        Least height of a gently rising spout's outer part as a share of the body's top:
        a spout pours once the liquid reaches its outlet, so it sits in the upper part of
        the body, while handles are centred about mid-height. Tune split: jug spouts
        measured 0.83-0.88, handles seen in part at most 0.63.
    spout_max_height : float
        Largest height of a spout's outer part as a share of the body's top: a long handle
        rises above the rim (a pan's, 8-22 degrees over 170-230 mm), an outlet above the lid
        would not pour. Tune split: pan handles measured 1.56-2.1, spouts at most 0.88.
    flat_grip_height : float
        A grip (neither a loop nor a spout) whose height span (5th-95th percentile) is under
        this share of the body's top is flat: its label and tags get the word ``"flat"``.
        Real-world: a kettle's handle takes the whole hand (7-9 cm broad, ANSUR II hand
        breadth) on a 15-26 cm body, at least 0.27 of its height, while a pot's lug is a bar
        1-3 cm thick on a 10-17 cm pot. Tune split (20 seeds each of kettles, cups, pots and
        pans): kettle handles seen as grips or loops spanned 0.33-0.65 of the top (one 0.07
        piece of a handle split in two), cup handles 0.35-0.57, pan handles rising over the
        rim 0.6-1.15; kettle spouts read as grips 0.07-0.10 and pot lugs 0.04-0.07 (flat);
        0.2 lies between.
    spout_roots_below : float
        The percentile of a spout's roots' heights that must lie below its outer part (a
        thick short spout's roots straddle its own height). Tune split: 75 found 66 % of the
        jug spouts (90: 45 %) and took no cup or mug handle for a spout (50 took one).
    loop_gap : float
        A group is a loop when it meets the body (its inner quarter) both above and below
        its outer part by at least this share of its height span ... Tune split: mug, cup
        and kettle handles seen whole measured 0.45-0.63, spouts mostly under 0.35.
    loop_hole : float
        ... and at most this share of those roots lie within this share of the span of the
        outer part's height: the hole between a loop and the body. Tune split: C-shaped
        handles measured at most 0.1, a jug's solid spout 0.22-0.38.
    pair_angle_deg : float
        The only two handle-like protrusions of a body, when at least this far apart in
        azimuth around the body's axis, ... Real-world: two side handles are mounted
        opposite (180 degrees); the margin allows for the axis fitted from one view.
    pair_height : float
        ... whose outer parts differ in height by at most this share of the body's top, ...
        Real-world: a pot's side handles are mounted at one height; a jug's spout and handle
        lie about 0.3 of the height apart.
    pair_reach : float
        ... and whose reaches differ by at most this factor are a pair. Real-world: a pot's
        two handles are one part made twice.
    merge_angle_deg : float
        Pieces of protrusion within this azimuth of each other about the body's axis ...
        Real-world: a mug handle 8-16 mm thick 50-70 mm from the axis spans 7-18 degrees;
        distinct parts (a handle and a spout) are 90-180 degrees apart.
    merge_gap : float
        ... that come within this share of the body's mean radius of each other are one
        protrusion (a dark handle broken up by depth dropout). Real-world: a fifth of a
        mug's 34-49 mm radius is 7-10 mm, wider than a dropout hole of a few pixels and
        narrower than the 25-45 mm a pot's handle stands off its wall.
    opening_depth : float
        A point seen through the top is evidence of an opening when it lies below the top
        band by at least this share of the rim's diameter (a cavity, not a step of the top).
        Real-world: 0.1 of a 70-280 mm rim is 7-28 mm, where a mug's far inner wall shows
        40-70 mm below its rim and a pan's floor 35-60 mm, and a comb's teeth sit 3-5 mm
        below its grip.
    opening_inside : float
        The camera ray of a point seen through an opening crosses the top's plane inside the
        rim (the plan hull of the top band) shrunk by this factor about its centroid: well
        inside, not at the near edge. Tune split: no closed top (travel mugs, thermoses,
        bottles, kettles, boxes) had a point seen through it.
    opening_min_share : float
        Least share of the object's points seen through the top (and deep) for it to be
        open. Tune split: open mugs measured 0.13-0.26, cups 0.19-0.41, pots and pans
        0.33-0.55; closed tops 0.
    link_spacings : float
        Points closer than this many times the median spacing between neighbouring points
        are connected (protrusion growth, structures above the top): the sensor's own
        resolution, not the object's size; 3 bridges single missing pixels.
    noise_sigmas : float
        Distances within this many standard deviations of the depth noise (measured on the
        object's own depth image, see :func:`_depth_noise`) are noise: a floor under the
        section's tolerance and the protrusion thresholds. Real-world: +-2.5 sigma holds
        99 % of Gaussian noise.
    min_part_points : int
        Candidates with fewer valid points are dropped (protrusions: twice as many).
    first_id : int
        ID of the first candidate.

    Raises
    ------
    ConfigError
        When a ratio is not a finite number > 0, ``protrusion_grow`` is not below
        ``protrusion_reach``, or a count is outside its range: ``slices`` in [2, 1000],
        ``min_end_slices`` in [1, slices // 2], ``height_bands`` in [4, 1000],
        ``min_part_points`` in [1, 1 000 000], ``first_id`` in [0, 2**31 - 1]. The upper
        bounds are far beyond any use (1000 slices of a 30 cm tool are 0.3 mm, below the
        depth camera's pixel pitch) and bound the work and memory per object.
    """

    standing_flatness: float = 0.45
    tall_share: float = 0.5
    opening_span: float = 0.33
    slices: int = 12
    min_end_slices: int = 1
    max_taper_slices: int = 2
    taper_height_tolerance: float = 1.0
    section_tolerance: float = 0.06
    side_view_share: float = 0.1
    height_bands: int = 24
    thick_section: float = 0.5
    arch_span: float = 0.35
    arch_thinness: float = 0.4
    top_band_fraction: float = 0.15
    lid_step: float = 0.15
    lid_depth: float = 0.3
    body_split_fraction: float = 0.5
    floor_height: float = 0.25
    protrusion_reach: float = 0.12
    protrusion_grow: float = 0.03
    min_reach: float = 0.2
    edge_height: float = 0.8
    edge_evenness: float = 0.6
    spout_rise: float = 0.5
    spout_gentle_rise: float = 0.15
    spout_outlet_height: float = 0.7
    spout_max_height: float = 1.1
    flat_grip_height: float = 0.2
    spout_roots_below: float = 75.0
    loop_gap: float = 0.4
    loop_hole: float = 0.15
    pair_angle_deg: float = 140.0
    pair_height: float = 0.2
    pair_reach: float = 2.0
    merge_angle_deg: float = 25.0
    merge_gap: float = 0.2
    opening_depth: float = 0.1
    opening_inside: float = 0.85
    opening_min_share: float = 0.04
    link_spacings: float = 3.0
    noise_sigmas: float = 2.5
    min_part_points: int = 15
    first_id: int = 1

    def __post_init__(self) -> None:
        defaults = {item.name: item.default for item in fields(self)}
        float_max = 1.7976931348623157e308  # the largest float
        for item in fields(self):
            value = getattr(self, item.name)
            if item.type not in (float, "float"):
                continue
            zero_ok = item.name in _MAY_BE_ZERO
            number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            # NaN fails both comparisons; exact for a huge int
            if not (number and (0 <= value if zero_ok else 0 < value) and value <= float_max):
                raise ConfigError(describe(f"PartsConfig.{item.name}",
                                           f"a finite number {'>=' if zero_ok else '>'} 0", repr(value),
                                           f"The default is {defaults[item.name]!r}."))
        if self.spout_roots_below > 100:
            raise ConfigError(describe("PartsConfig.spout_roots_below", "a percentile in (0, 100]",
                                       repr(self.spout_roots_below),
                                       f"The default is {defaults['spout_roots_below']!r}."))
        if self.protrusion_grow >= self.protrusion_reach:
            raise ConfigError(describe("PartsConfig.protrusion_grow", f"less than protrusion_reach = "
                                       f"{self.protrusion_reach}", self.protrusion_grow))
        # Counts: the upper bounds are far beyond any use and bound the work per object (slices = 10**9
        # allocated 7.5 GiB); min_end_slices: both ends of the profile must fit in the slices.
        for name, low, high in (("slices", 2, 1000), ("height_bands", 4, 1000), ("min_part_points", 1, 1_000_000),
                                ("first_id", 0, 2**31 - 1), ("min_end_slices", 1, None),
                                ("max_taper_slices", 0, 1000)):
            value = getattr(self, name)
            high = self.slices // 2 if high is None else high  # slices is checked by then
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
                bound = f"[{low}, {high}]" if name != "min_end_slices" else f"[1, slices // 2] = [1, {high}]"
                raise ConfigError(describe(f"PartsConfig.{name}", f"an integer in {bound}", repr(value),
                                           f"Set it within that range (the default is {defaults[name]!r})."))


@dataclass(frozen=True)
class PartCue:
    """Measured geometry of one part candidate (base frame, metres).

    Attributes
    ----------
    label : str
        The cue label (``"narrow thick end"``, ``"handle-like protrusion"``, ``"lower body"``, ``"top"``).
    tags : tuple of str
        All tags that describe it (``("narrow", "thick", "end")``); a superset of the label's words
        (``"loop"``, ``"open"``, ``"arch"`` ... say what the tests found).
    extent_across_m : float
        Extent across the object's main axis (elongated), the body's least wall diameter over
        the band's heights (body bands: where a side grasp of a tapered body fits best), the
        body's median diameter (top, inside), or the reach beyond the body's wall (protrusions,
        arches: their span).
    height_m : float
        95th percentile of the part's height above the table.
    points : int
        Valid depth points in the part.
    """

    label: str
    tags: tuple[str, ...]
    extent_across_m: float
    height_m: float
    points: int


@dataclass(frozen=True)
class ShapeReading:
    """How an object was read, and the measurements that decided it (all ratios).

    Attributes
    ----------
    shape : {"elongated", "upright"}
        A tool lying flat, or something standing.
    flatness : float
        Height / footprint length.
    tall_share : float
        Share of the profile slices at least half as tall as the object, in [0, 1].
    opening_span : float
        Diameter of a detected opening / footprint length (0 when no opening was found or
        looked for).
    reason : str
        The test that decided, in words.
    """

    shape: Shape
    flatness: float
    tall_share: float
    opening_span: float
    reason: str


@dataclass(frozen=True, eq=False)
class GeometricParts:
    """Part candidates of one object with their cues.

    Attributes
    ----------
    candidates : Candidates
        ``kind="part"`` masks with consecutive IDs; ``labels`` are the cue labels.
    cues : tuple of PartCue
        One per candidate, in ID order.
    shape : {"elongated", "upright"}
        How the object was read.
    height_m : float
        Object height above the table.
    elongation : float
        Footprint length / width (5th-95th percentile extents along and across the
        footprint's principal axis), > 0.
    reading : ShapeReading, optional
        The measurements behind ``shape`` (None from proposers that do not read shapes).
    """

    candidates: Candidates
    cues: tuple[PartCue, ...]
    shape: Shape
    height_m: float
    elongation: float = 1.0
    reading: ShapeReading | None = None


def clear_of(observation: Observation, region_mask: NDArray[np.bool_], avoid_mask: NDArray[np.bool_],
             clearance_m: float, max_distance_m: float | None = None) -> NDArray[np.bool_]:
    """The pixels of ``region_mask`` whose 3D point is farther than ``clearance_m`` from every ``avoid_mask`` point.

    A grasp centred there keeps the hand (fingers and palm reach a few centimetres
    around the centre) off the parts the task needs free. With ``max_distance_m`` the
    region also keeps only points within that distance of the avoided part (a band
    next to it: a tool's handle near its heavy working end, where the torque on the
    grip is smallest). Pixels without valid depth are dropped from the region.

    Parameters
    ----------
    observation : Observation
        The frame both masks belong to.
    region_mask, avoid_mask : numpy.ndarray of bool, shape (H, W)
    clearance_m : float
        Least distance in metres (>= 0).
    max_distance_m : float, optional
        Largest distance in metres (> ``clearance_m``); None: no upper bound.

    Returns
    -------
    numpy.ndarray of bool, shape (H, W)
    """
    from scipy.spatial import cKDTree

    if not np.isfinite(clearance_m) or clearance_m < 0:
        raise InputError(describe("clearance_m", "a distance >= 0 in metres", clearance_m))
    if max_distance_m is not None and not (np.isfinite(max_distance_m) and max_distance_m > clearance_m):
        raise InputError(describe("max_distance_m", f"None or a distance > clearance_m = {clearance_m}",
                                  max_distance_m))
    region_px, region_points = observation.points_cam(region_mask)
    _, avoid_points = observation.points_cam(avoid_mask)
    keep = np.ones(len(region_points), bool)
    if len(avoid_points) and len(region_points) and (clearance_m > 0 or max_distance_m is not None):
        distance, _ = cKDTree(avoid_points).query(region_points)
        keep = distance > clearance_m
        if max_distance_m is not None:
            keep &= distance <= max_distance_m
    return _mask_from(region_px, keep, observation.depth_m.shape)


def _mask_from(pixels_vu: NDArray[np.int64], keep: NDArray[np.bool_], shape: tuple[int, int]) -> NDArray[np.bool_]:
    mask = np.zeros(shape, bool)
    mask[pixels_vu[keep, 0], pixels_vu[keep, 1]] = True
    return mask


def _robust_range(values: NDArray[np.float64]) -> float:
    if len(values) < 2:
        return 0.0
    low, high = np.percentile(values, [5, 95])
    return float(high - low)


@dataclass(frozen=True)
class ObjectGeometry:
    """Coarse size and shape of one object from its visible depth points (base frame, metres).

    Attributes
    ----------
    shape : {"elongated", "upright"}
        A tool lying flat, or something standing (see :func:`read_shape`).
    height_m : float
        99th percentile of the points' height above the table.
    length_m, width_m : float
        5th-95th percentile extents along and across the footprint's principal axis
        (a single view sees about half of a round body, so widths are underestimated).
    points : int
        Valid depth points.
    reading : ShapeReading, optional
        The measurements behind ``shape``.
    widest_m : float, optional
        Width of the footprint's widest cross-section: the largest 5th-95th percentile extent
        across the principal axis among ``PartsConfig.slices`` equal slices along it that hold
        at least ``min_part_points`` points (a hammer's head, a spoon's bowl).
    taper : float, optional
        ``widest_m`` over the median of those slices' widths (1 for a uniform strip).
    """

    shape: Shape
    height_m: float
    length_m: float
    width_m: float
    points: int
    reading: ShapeReading | None = None
    widest_m: float | None = None
    taper: float | None = None

    @property
    def elongation(self) -> float:
        """length / width."""
        return self.length_m / self.width_m


@dataclass(frozen=True, eq=False)
class _Cloud:
    """An object's valid points (pipeline-internal): pixels, base-frame points with heights above the table."""

    pixels: NDArray[np.int64]  # (N, 2) row, column
    xyz: NDArray[np.float64]  # (N, 3) base frame, z above the table
    camera: NDArray[np.float64]  # (3,) camera origin, same frame
    along: NDArray[np.float64]  # (N,) coordinate along the footprint's principal axis
    across: NDArray[np.float64]  # (N,) coordinate across it
    geometry: ObjectGeometry  # without reading
    image_shape: tuple[int, int]
    noise_m: float  # the depth noise measured on the object (standard deviation, metres)

    @property
    def z(self) -> NDArray[np.float64]:
        return self.xyz[:, 2]


def _lift(observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float, cfg: PartsConfig) -> _Cloud:
    mask = observation.check_mask(object_mask)
    pixels, points_cam = observation.points_cam(mask)
    if len(points_cam) < 3 * cfg.min_part_points:
        raise InputError(describe("object_mask", f"at least {3 * cfg.min_part_points} pixels of valid depth",
                                  len(points_cam), "Isolate the object first; a tiny or depth-less mask has no parts."))
    xyz = transform_points(observation.T_base_from_cam, points_cam)
    xyz[:, 2] -= float(table_z_m)
    camera = np.asarray(observation.T_base_from_cam, float)[:3, 3].copy()
    camera[2] -= float(table_z_m)
    xy = xyz[:, :2]
    centre = xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov((xy - centre).T))
    along, across = (xy - centre) @ vecs[:, 1], (xy - centre) @ vecs[:, 0]
    height = float(np.percentile(xyz[:, 2], 99))
    length, width = _robust_range(along), max(_robust_range(across), 1e-3)
    geometry = ObjectGeometry("upright", height, length, width, len(xyz))
    return _Cloud(pixels, xyz, camera, along, across, geometry, mask.shape, _depth_noise(observation, mask))


def _depth_noise(observation: Observation, mask: NDArray[np.bool_]) -> float:
    """The depth noise on the object: the robust spread of the depth's second difference along image rows.

    On a surface smooth at the scale of a pixel the second difference ``d[u+1] - 2 d[u] +
    d[u-1]`` is noise of variance 6 sigma^2; its median absolute deviation (x 1.4826) is
    robust to the edges. A floor of 0.1 mm keeps a noiseless rendering usable.
    """
    depth = np.where(mask & observation.valid_depth, np.nan_to_num(observation.depth_m, nan=0.0), np.nan)
    second = depth[:, 2:] - 2 * depth[:, 1:-1] + depth[:, :-2]
    values = second[np.isfinite(second)]
    if len(values) < 10:
        return 1e-4
    mad = float(np.median(np.abs(values - np.median(values))))
    return max(1.4826 * mad / np.sqrt(6.0), 1e-4)


# ---------------------------------------------------------------------------------------- shape reading


def _slice_index(along: NDArray[np.float64], slices: int) -> NDArray[np.int64]:
    low, high = np.percentile(along, [1, 99])
    edges = np.linspace(low, high, slices + 1)
    return np.clip(np.searchsorted(edges, along, side="right") - 1, 0, slices - 1)


def _profile(cloud: _Cloud, cfg: PartsConfig) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.bool_]]:
    """GHS slices along the footprint's axis: slice of each point, (log width, log height) per slice, valid slices."""
    index = _slice_index(cloud.along, cfg.slices)
    features = np.zeros((cfg.slices, 2))
    valid = np.zeros(cfg.slices, bool)
    for k in range(cfg.slices):
        members = index == k
        if members.sum() >= max(5, cfg.min_part_points // 3):
            width = max(_robust_range(cloud.across[members]), 1e-3)
            height = max(float(np.percentile(cloud.z[members], 95)), 1e-3)
            features[k] = np.log([width, height])
            valid[k] = True
    return index, features, valid


def _reading(cloud: _Cloud, cfg: PartsConfig) -> tuple[ShapeReading, _Body | None]:
    """The shape reading and, when it was built, the upright body model."""
    geometry = cloud.geometry
    flatness = geometry.height_m / max(geometry.length_m, 1e-6)
    _, features, valid = _profile(cloud, cfg)
    heights = np.exp(features[valid, 1])
    tall = float(np.mean(heights >= 0.5 * geometry.height_m)) if len(heights) else 1.0
    if flatness >= cfg.standing_flatness:
        if tall >= cfg.tall_share:
            return ShapeReading("upright", flatness, tall, 0.0,
                                f"not flat (height / length {flatness:.2f} >= {cfg.standing_flatness}) and tall along "
                                f"{tall:.0%} of its footprint"), None
        return ShapeReading("elongated", flatness, tall, 0.0,
                            f"tall along only {tall:.0%} of its footprint (< {cfg.tall_share:.0%}): a tool with a "
                            "tall end"), None
    body = _body_model(cloud, cfg)
    span = 0.0
    if body is not None and body.is_open:
        span = _robust_range(cloud.along[body.open_points]) / max(geometry.length_m, 1e-6)
    if span >= cfg.opening_span:
        return ShapeReading("upright", flatness, tall, span,
                            f"flat (height / length {flatness:.2f}) but an opening spans {span:.0%} of its "
                            f"footprint (>= {cfg.opening_span:.0%}): an open container"), body
    return ShapeReading("elongated", flatness, tall, span,
                        f"flat: height / length {flatness:.2f} < {cfg.standing_flatness}"), body


def read_shape(observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float,
               config: PartsConfig | None = None) -> ShapeReading:
    """Tool lying flat or standing container (see the module docstring), with the measurements.

    Parameters
    ----------
    observation : Observation
    object_mask : numpy.ndarray of bool, shape (H, W)
    table_z_m : float
        Height of the table surface in the base frame, metres.
    config : PartsConfig, optional

    Returns
    -------
    ShapeReading
        The shape and the ratios that decided it, with the reason in words.

    Raises
    ------
    InputError
        If the mask holds fewer than ``3 * min_part_points`` valid depth points.
    """
    cfg = config or PartsConfig()
    return _reading(_lift(observation, object_mask, table_z_m, cfg), cfg)[0]


def measure_object(observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float,
                   config: PartsConfig | None = None) -> ObjectGeometry:
    """The :class:`ObjectGeometry` of the object in ``object_mask``.

    Raises
    ------
    InputError
        If the mask holds fewer than ``3 * min_part_points`` valid depth points.
    """
    cfg = config or PartsConfig()
    cloud = _lift(observation, object_mask, table_z_m, cfg)
    reading, _ = _reading(cloud, cfg)
    g = cloud.geometry
    widest, taper = _sections(cloud, cfg)
    return ObjectGeometry(reading.shape, g.height_m, g.length_m, g.width_m, g.points, reading, widest, taper)


def _sections(cloud: _Cloud, cfg: PartsConfig) -> tuple[float, float]:
    """The widest cross-section across the principal axis and the taper (see :class:`ObjectGeometry`)."""
    low, high = np.percentile(cloud.along, [5, 95])
    index = np.clip(((cloud.along - low) / max(high - low, 1e-9) * cfg.slices).astype(np.int64), 0, cfg.slices - 1)
    widths = [_robust_range(cloud.across[index == k]) for k in range(cfg.slices)
              if np.count_nonzero(index == k) >= cfg.min_part_points]
    if high <= low or not widths:
        return cloud.geometry.width_m, 1.0
    widest = max(widths)
    return widest, widest / max(float(np.median(widths)), 1e-3)


def geometric_parts(observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float,
                    config: PartsConfig | None = None) -> GeometricParts:
    """Part candidates of the object in ``object_mask`` (see the module docstring).

    Parameters
    ----------
    observation : Observation
        The RGB-D frame (depth and ``T_base_from_cam`` are used).
    object_mask : numpy.ndarray of bool, shape (H, W)
        The object's pixels.
    table_z_m : float
        Height of the table surface in the base frame, metres.
    config : PartsConfig, optional

    Returns
    -------
    GeometricParts

    Raises
    ------
    InputError
        If the mask holds fewer than ``3 * min_part_points`` valid depth points.
    """
    cfg = config or PartsConfig()
    cloud = _lift(observation, object_mask, table_z_m, cfg)
    reading, body = _reading(cloud, cfg)
    if reading.shape == "elongated":
        masks, cues = _elongated(cloud, cfg)
    else:
        body = body if body is not None else _body_model(cloud, cfg)
        masks, cues = _upright(cloud, body, cfg) if body is not None else _bands_only(cloud, cfg)
    stack = np.stack(masks) if masks else np.zeros((0,) + cloud.image_shape, bool)
    candidates = Candidates(stack, tuple(c.label for c in cues), np.ones(len(cues)), ("geometric-cues",) * len(cues),
                            first_id=cfg.first_id, kind="part")
    return GeometricParts(candidates, tuple(cues), reading.shape, cloud.geometry.height_m, cloud.geometry.elongation,
                          reading)


class GeometricPartProposer:
    """The ``geometric-cues`` part proposer as a registry backend (see :func:`geometric_parts`).

    Parameters
    ----------
    config : PartsConfig, optional
    """

    name = "geometric-cues"
    config_type = PartsConfig

    def __init__(self, config: PartsConfig | None = None) -> None:
        self.config = config or PartsConfig()

    def propose_parts(self, observation: Observation, object_mask: NDArray[np.bool_], table_z_m: float
                      ) -> GeometricParts:
        """Numbered part candidates of the object in ``object_mask`` with their cues."""
        return geometric_parts(observation, object_mask, table_z_m, self.config)


# ---------------------------------------------------------------------------------------- elongated objects


def _split_index(features: NDArray[np.float64], valid: NDArray[np.bool_], min_slices: int) -> int:
    """Slice index ``s`` that best splits the profile into two constant segments ``[0, s)`` and ``[s, M)``.

    The cost is the summed squared deviation of each segment's valid slices from its
    mean (a one-change-point least-squares fit); ties go to the split nearest the middle.
    """
    m = len(features)
    best, best_cost = m // 2, np.inf
    for split in range(min_slices, m - min_slices + 1):
        cost = 0.0
        for segment in (slice(0, split), slice(split, m)):
            values = features[segment][valid[segment]]
            if len(values):
                cost += float(((values - values.mean(axis=0)) ** 2).sum())
        key = cost + 1e-9 * abs(split - m / 2)
        if key < best_cost:
            best, best_cost = split, key
    return best


def _without_tapered_tips(features: NDArray[np.float64], valid: NDArray[np.bool_], most: int,
                          height_tolerance_m: float = 0.0) -> NDArray[np.bool_]:
    """``valid`` less the slices at either end where the tool tapers: narrower than the slice inside and no taller.

    "No taller" allows ``height_tolerance_m`` (the depth noise): a flat blade's point measures as
    high as the blade within the noise, sometimes a little higher.

    A blade's point or a rounded butt narrows over its last slice or two; left in the change-point
    fit, that one narrow slice was the best split, and the whole knife, blade and handle, became
    one end. A working end that is wider or taller than what leads to it (a hammer's head) is no
    taper and stays. At most ``most`` slices go from each end.
    """
    fitted = valid.copy()
    order = np.flatnonzero(valid)
    for step in (1, -1):
        ends = order if step == 1 else order[::-1]
        for k in range(min(most, len(ends) - 2)):
            here, inside = ends[k], ends[k + 1]
            narrower = features[here, 0] < features[inside, 0]
            no_taller = np.exp(features[here, 1]) <= np.exp(features[inside, 1]) + height_tolerance_m
            if not (narrower and no_taller):
                break
            fitted[here] = False
    return fitted


def _elongated(cloud: _Cloud, cfg: PartsConfig) -> tuple[list[NDArray[np.bool_]], list[PartCue]]:
    """Cut a lying tool where its cross-section changes (GHS slices + one change point)."""
    index, features, valid = _profile(cloud, cfg)
    fitted = _without_tapered_tips(features, valid, cfg.max_taper_slices, cfg.taper_height_tolerance * cloud.noise_m)
    split = _split_index(features, fitted, cfg.min_end_slices) if fitted.sum() >= 2 else cfg.slices // 2
    ends = [index < split, index >= split]
    widths = [_robust_range(cloud.across[e]) for e in ends]
    heights = [float(np.percentile(cloud.z[e], 95)) if e.any() else 0.0 for e in ends]
    masks, cues = [], []
    for k, keep in enumerate(ends):
        if keep.sum() < cfg.min_part_points:
            continue
        other = 1 - k
        wide = "wide" if widths[k] > widths[other] else "narrow"
        thick = "thick" if heights[k] > heights[other] else "thin"
        masks.append(_mask_from(cloud.pixels, keep, cloud.image_shape))
        cues.append(PartCue(f"{wide} {thick} end", (wide, thick, "end"), widths[k], heights[k], int(keep.sum())))
    return masks, cues


# ---------------------------------------------------------------------------------------- the upright body


@dataclass(frozen=True, eq=False)
class _Section:
    """The body's plan section: a circle or a rectangle about ``centre`` (pipeline-internal)."""

    kind: Literal["circle", "rectangle"]
    centre: NDArray[np.float64]  # (2,)
    radius_m: float  # circle radius; rectangle: half diagonal
    axes: NDArray[np.float64]  # (2, 2) rectangle axes as rows (circle: identity)
    half_m: NDArray[np.float64]  # (2,) rectangle half sizes (circle: radius, radius)
    fit_share: float  # share of the middle band's points within the tolerance

    def boundary(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance from the centre to the section's boundary along the azimuths ``theta`` (rad)."""
        if self.kind == "circle":
            return np.full(np.shape(theta), self.radius_m)
        direction = np.stack([np.cos(theta), np.sin(theta)], axis=-1) @ self.axes.T
        with np.errstate(divide="ignore"):
            reach = np.min(self.half_m / np.maximum(np.abs(direction), 1e-9), axis=-1)
        return np.asarray(reach, float)

    @property
    def mean_radius_m(self) -> float:
        """Radius of the circle of the section's area (rectangle: sqrt(4 a b / pi))."""
        if self.kind == "circle":
            return self.radius_m
        return float(np.sqrt(4 * self.half_m[0] * self.half_m[1] / np.pi))


@dataclass(frozen=True, eq=False)
class _Body:
    """The upright body model (pipeline-internal)."""

    section: _Section
    band_edges: NDArray[np.float64]  # (B + 1,) height bands, metres
    scale: NDArray[np.float64]  # (B,) wall radius / section boundary per band
    top_m: float  # the body's top (height above the table)
    above: NDArray[np.bool_]  # (N,) points above the top inside the section
    excess: NDArray[np.float64]  # (N,) distance beyond the wall, metres (negative inside)
    theta: NDArray[np.float64]  # (N,) azimuth about the axis
    open_points: NDArray[np.bool_]  # (N,) points seen through the top
    spacing_m: float  # median spacing between neighbouring points
    noise_m: float  # depth noise (standard deviation)

    @property
    def diameter_m(self) -> float:
        return 2 * self.section.mean_radius_m * float(np.median(self.scale))

    def narrowest_diameter_m(self, z_low: float, z_high: float) -> float:
        """The body's least wall diameter over the height bands that overlap ``[z_low, z_high]`` (metres).

        A tapered body (a tumbler, a bottle's shoulder) is narrower at some heights than its
        median: a side grasp at that height closes across the narrow section, which is what a
        gripper's stroke must admit. Bands above the body's top repeat the top band's scale.
        """
        lows, highs = self.band_edges[:-1], self.band_edges[1:]
        overlap = (highs > z_low) & (lows < min(z_high, self.top_m))
        if not overlap.any():
            return self.diameter_m
        return 2 * self.section.mean_radius_m * float(np.min(self.scale[overlap]))

    def beyond(self, share: float, sigmas: float) -> float:
        """A distance beyond the wall: ``share`` of the mean radius, at least ``sigmas`` noise deviations."""
        return max(share * self.section.mean_radius_m, sigmas * self.noise_m)

    @property
    def is_open(self) -> bool:
        return bool(self.open_points.any())


def _fit_circle(xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Algebraic (Kasa) least-squares circle through 2D points; None when degenerate."""
    a = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy**2).sum(axis=1)
    try:
        solution, *_ = np.linalg.lstsq(a, b, rcond=None)
    except np.linalg.LinAlgError:
        return None
    centre = solution[:2]
    radius_sq = solution[2] + centre @ centre
    if not np.isfinite(radius_sq) or radius_sq <= 0:
        return None
    return centre, float(np.sqrt(radius_sq))


def _ransac_circle(points: NDArray[np.float64], tolerance_m: float, iterations: int = 200, max_points: int = 3000
                   ) -> tuple[NDArray[np.float64], float, float] | None:
    """A circle through most of ``points`` (seeded RANSAC on 3-point circles, then a least-squares refit).

    Returns the centre, radius and the share of points within ``tolerance_m`` of it, or None
    when no circle with a radius below the points' own extent was found.
    """
    rng = np.random.default_rng(0)
    if len(points) > max_points:
        points = points[rng.choice(len(points), max_points, replace=False)]
    extent = float(np.ptp(points, axis=0).max())
    best: NDArray[np.bool_] | None = None
    for _ in range(iterations):
        fit = _fit_circle(points[rng.choice(len(points), 3, replace=False)])
        if fit is None or fit[1] > extent:
            continue
        inliers = np.abs(np.linalg.norm(points - fit[0], axis=1) - fit[1]) < tolerance_m
        if best is None or inliers.sum() > best.sum():
            best = inliers
    if best is None or best.sum() < 3:
        return None
    refit = _fit_circle(points[best])
    if refit is None:
        return None
    fits = np.abs(np.linalg.norm(points - refit[0], axis=1) - refit[1]) < tolerance_m
    return refit[0], refit[1], float(np.mean(fits))


def _rectangle_distance(xy: NDArray[np.float64], centre: NDArray[np.float64], axes: NDArray[np.float64],
                        half: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unsigned distance of points to a rectangle's outline."""
    local = np.abs((xy - centre) @ axes.T) - half
    outside = np.linalg.norm(np.maximum(local, 0.0), axis=1)
    inside = np.minimum(np.max(local, axis=1), 0.0)
    return outside + np.abs(inside)


def _fit_rectangle(xy: NDArray[np.float64], wall_xy: NDArray[np.float64], tolerance_m: float
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float] | None:
    """The bounding rectangle of ``xy`` (one side along an edge of its hull) whose outline most wall points lie near.

    The rectangle bounds the 1st-99th percentiles of ``xy`` along its axes (all of the
    object: a closed top shows the whole plan where one view sees a single side face).
    Returns the centre, axes (rows), half sizes and the share of ``wall_xy`` within
    ``tolerance_m`` of the outline (ties: the smaller area), or None for degenerate points.
    Scoring the outline rather than the area matters for one view of a box, whose two
    visible faces make a right triangle hull: bounding it along a leg or along the
    hypotenuse gives the same area.
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return None
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.round(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2), 4))
    best: tuple[float, float, NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None
    for angle in angles:
        axes = np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]])
        local = xy @ axes.T
        low, high = np.percentile(local, 1, axis=0), np.percentile(local, 99, axis=0)  # stray depth pixels out
        centre, half = (low + high) / 2 @ axes, (high - low) / 2
        share = float(np.mean(_rectangle_distance(wall_xy, centre, axes, half) < tolerance_m))
        area = float(np.prod(high - low))
        if best is None or (share, -area) > (best[0], -best[1]):
            best = (share, area, centre, axes, half)
    if best is None:
        return None
    return best[2], best[3], best[4], best[0]


def _section(xy: NDArray[np.float64], all_xy: NDArray[np.float64], noise_m: float, cfg: PartsConfig
             ) -> _Section | None:
    """The body's plan section: the circle or rectangle that fits more of the middle band's points ``xy``.

    The circle is fitted to the middle band (RANSAC), the rectangle bounds all the
    object's plan points ``all_xy`` (see :func:`_fit_rectangle`).
    """
    _, minor = _plan_extents(xy)
    if minor <= 0:
        return None
    # the band's minor extent in plan is about a body's visible depth (0.7 of the radius for one
    # view of a cylinder) whatever sticks out sideways; a share of it is the fit's tolerance
    tolerance = max(cfg.section_tolerance * minor, cfg.noise_sigmas * noise_m)
    circle = _ransac_circle(xy, tolerance)
    rectangle = _fit_rectangle(all_xy, xy, tolerance)
    rect_share = rectangle[3] if rectangle is not None else -1.0
    if circle is not None and circle[2] >= rect_share:
        centre, radius, share = circle
        return _Section("circle", centre, radius, np.eye(2), np.array([radius, radius]), share)
    if rectangle is None:
        return None
    centre, axes, half, _ = rectangle
    return _Section("rectangle", centre, float(np.linalg.norm(half)), axes, half, rect_share)


def _point_spacing(xyz: NDArray[np.float64]) -> float:
    """Median distance between neighbouring points (the sensor's resolution on this object)."""
    from scipy.spatial import cKDTree

    sample = xyz if len(xyz) <= 4000 else xyz[np.random.default_rng(0).choice(len(xyz), 4000, replace=False)]
    distance, _ = cKDTree(xyz).query(sample, k=2)
    return max(float(np.median(distance[:, 1])), 1e-6)


def _components(xyz: NDArray[np.float64], link_m: float) -> NDArray[np.int64]:
    """Connected components of points closer than ``link_m`` (labels 0..K-1)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if len(xyz) == 0:
        return np.zeros(0, np.int64)
    pairs = cKDTree(xyz).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(xyz), len(xyz)))
    _, labels = connected_components(graph, directed=False)
    return np.asarray(labels, np.int64)


def _plan_extents(xy: NDArray[np.float64]) -> tuple[float, float]:
    """Major and minor extent (5th-95th percentile along the principal axes) of plan points."""
    if len(xy) < 3:
        return 0.0, 0.0
    centred = xy - xy.mean(axis=0)
    _, vecs = np.linalg.eigh(np.cov(centred.T))
    return _robust_range(centred @ vecs[:, 1]), _robust_range(centred @ vecs[:, 0])


def _plan_outline(xy: NDArray[np.float64], members: NDArray[np.bool_], sectors: int = 72) -> NDArray[np.bool_]:
    """The points of ``members`` on their plan's outline: the outer tenth in each azimuth sector about the centroid.

    Handles and spouts take a few sectors; a circle or rectangle fitted to the outline's
    majority is the body's wall as seen from above.
    """
    index = np.flatnonzero(members)
    result = np.zeros(len(xy), bool)
    if len(index) == 0:
        return result
    offsets = xy[index] - np.median(xy[index], axis=0)
    sector = ((np.arctan2(offsets[:, 1], offsets[:, 0]) + np.pi) / (2 * np.pi) * sectors).astype(int) % sectors
    radial = np.linalg.norm(offsets, axis=1)
    for k in range(sectors):
        in_sector = sector == k
        if in_sector.sum() >= 3:
            result[index[in_sector & (radial >= np.percentile(radial[in_sector], 90))]] = True
    return result


def _body_model(cloud: _Cloud, cfg: PartsConfig) -> _Body | None:
    """Section, per-height wall radius, top, and the points seen through the top; None without a section."""
    z, xy = cloud.z, cloud.xyz[:, :2]
    height = cloud.geometry.height_m
    edges = np.linspace(0.0, max(height, 1e-6), cfg.height_bands + 1)
    band = np.clip(np.searchsorted(edges, z, side="right") - 1, 0, cfg.height_bands - 1)
    # the body's top: from the top down, the first band thick across in plan (a section, not a bar or a
    # knob above it), against the typical thickness of the bands of the object's lower half
    minors = np.full(cfg.height_bands, np.nan)
    for b in range(cfg.height_bands):
        members = band == b
        if members.sum() >= cfg.min_part_points // 3 + 3:
            minors[b] = _plan_extents(xy[members])[1]
    lower = minors[: cfg.height_bands // 2]
    if not np.isfinite(minors).any():
        return None
    # the typical thickness of the lower half's bands, or of all bands when the lower half is hidden (from above)
    reference = float(np.nanmedian(lower if np.isfinite(lower).sum() >= 3 else minors))
    thick = np.flatnonzero(np.nan_to_num(minors, nan=0.0) >= cfg.thick_section * reference)
    top_band = int(thick.max()) if len(thick) else cfg.height_bands - 1
    top_m = float(np.percentile(z[band == top_band], 95))
    below = z <= top_m
    middle = (z > 0.2 * top_m) & (z < 0.7 * top_m)
    if middle.sum() < max(3 * cfg.min_part_points, cfg.side_view_share * below.sum()):
        middle = _plan_outline(xy, below)  # seen from above: the side walls hide, the plan's outline is the wall
    section = _section(xy[middle], xy[below], cloud.noise_m, cfg)
    if section is None:
        return None
    offsets = xy - section.centre
    theta = np.arctan2(offsets[:, 1], offsets[:, 0])
    radial = np.linalg.norm(offsets, axis=1)
    boundary = section.boundary(theta)
    ratio = radial / np.maximum(boundary, 1e-9)
    inside = ratio <= 1.0 + cfg.protrusion_reach
    grow = max(cfg.protrusion_grow * section.mean_radius_m, cfg.noise_sigmas * cloud.noise_m)
    # what is seen through the top (an open container's inside) is not wall: found against the section itself
    open_points = _seen_through(cloud, top_m, radial - boundary < grow, cfg)
    # the wall radius per band (tapers, steps): a high quantile (70th percentile) of the ratio among the band's
    # points near the section, so that an inner wall seen over the rim or a floor does not pull it in; a median
    # over three bands smooths it
    scale = np.ones(cfg.height_bands)
    known = np.zeros(cfg.height_bands, bool)
    near = (ratio > 0.5) & (ratio < 1.0 + cfg.protrusion_reach) & ~open_points
    for b in range(top_band + 1):
        members = near & (band == b)
        if members.sum() >= cfg.min_part_points:
            scale[b] = float(np.percentile(ratio[members], 70))
            known[b] = True
    if known.any():
        idx = np.arange(cfg.height_bands)
        scale = np.interp(idx, idx[known], scale[known])
        smoothed = scale.copy()
        for b in range(cfg.height_bands):
            smoothed[b] = float(np.median(scale[max(0, b - 1): b + 2]))
        scale = smoothed
        scale[top_band + 1:] = scale[top_band]
    excess = radial - boundary * scale[band]
    above = (band > top_band) & inside  # above the highest thick band
    spacing = _point_spacing(cloud.xyz)
    return _Body(section, edges, scale, top_m, above, excess, theta, open_points, spacing, cloud.noise_m)


def _seen_through(cloud: _Cloud, top_m: float, body: NDArray[np.bool_], cfg: PartsConfig) -> NDArray[np.bool_]:
    """Points inside the rim lower than the rim (see the module docstring).

    The rim is the plan hull of the top band's body points, shrunk about its centroid by
    ``opening_inside``; a point below the top band whose camera ray crosses the top's plane
    inside that hull is seen through the top. The body is open when at least
    ``opening_min_share`` of its points are seen through and lie ``opening_depth`` of the
    rim's diameter below the band (a closed top hides them); empty otherwise.
    """
    from scipy.spatial import Delaunay, QhullError

    z = cloud.z
    rim_low = top_m * (1.0 - cfg.top_band_fraction)
    rim = body & (z >= rim_low) & (z <= top_m)
    below = body & (z < rim_low)
    result = np.zeros(len(z), bool)
    if rim.sum() < cfg.min_part_points or below.sum() < cfg.min_part_points or cloud.camera[2] <= top_m:
        return result
    rim_xy = cloud.xyz[rim, :2]
    centroid = rim_xy.mean(axis=0)
    try:
        hull = Delaunay(centroid + cfg.opening_inside * (rim_xy - centroid))
    except (QhullError, ValueError):
        return result
    points = cloud.xyz[below]
    t = (top_m - cloud.camera[2]) / (points[:, 2] - cloud.camera[2])
    crossing = cloud.camera[:2] + t[:, None] * (points[:, :2] - cloud.camera[:2])
    through = hull.find_simplex(crossing) >= 0
    rim_diameter, _ = _plan_extents(rim_xy)
    deep = points[:, 2] < rim_low - cfg.opening_depth * rim_diameter  # well below the rim: the evidence
    if (through & deep).sum() < max(cfg.min_part_points, cfg.opening_min_share * len(z)):
        return result
    result[np.flatnonzero(below)] = through
    return result


# ---------------------------------------------------------------------------------------- upright parts


@dataclass(frozen=True)
class _Protrusion:
    """One classified protrusion (pipeline-internal); its tags end with ``"loop"``, ``"grip"`` or ``"rising"``
    (a flat grip's start with ``"flat"``)."""

    kind: Literal["handle", "spout"]
    tags: tuple[str, ...]
    reach_m: float
    azimuth: float  # rad, about the body's axis
    tip_m: float  # median height of its outer quarter

    def pairs_with(self, other: _Protrusion, body: _Body, cfg: PartsConfig) -> bool:
        """Two handles on opposite sides at about one height with about one reach."""
        gap = abs(np.degrees(np.angle(np.exp(1j * (self.azimuth - other.azimuth)))))
        return bool(self.kind == other.kind == "handle"
                    and gap >= cfg.pair_angle_deg and abs(self.tip_m - other.tip_m) <= cfg.pair_height * body.top_m
                    and max(self.reach_m, other.reach_m) <= cfg.pair_reach * min(self.reach_m, other.reach_m))


def _classify(group: NDArray[np.bool_], cloud: _Cloud, body: _Body, cfg: PartsConfig) -> _Protrusion | None:
    """Spout, handle (loop or grip), or None (a bump or an edge of the body); see the module docstring."""
    e, z = body.excess[group], cloud.z[group]
    reach = float(np.percentile(e, 95))
    if reach < body.beyond(cfg.min_reach, 2 * cfg.noise_sigmas):
        return None
    z_span = float(np.percentile(z, 95) - np.percentile(z, 5))
    if z_span >= cfg.edge_height * body.top_m:
        bands = np.clip(((z - float(z.min())) / max(z_span, 1e-9) * 6).astype(int), 0, 5)
        per_band = np.array([float(e[bands == b].max()) for b in range(6) if (bands == b).sum() >= 3])
        if len(per_band) >= 4 and float(per_band.min()) >= cfg.edge_evenness * float(per_band.max()):
            return None  # as tall as the body and as far out at every height: an edge of it
    offsets = np.column_stack([np.cos(body.theta[group]), np.sin(body.theta[group])]).mean(axis=0)
    azimuth = float(np.arctan2(offsets[1], offsets[0]))
    inner_cut, outer_cut = np.percentile(e, [25, 75])
    inner, outer = e <= inner_cut, e >= outer_cut
    tip = float(np.median(z[outer]))
    roots = z[inner]
    gap = cfg.loop_gap * max(z_span, 1e-9)
    hole = float(np.mean(np.abs(roots - tip) < cfg.loop_hole * max(z_span, 1e-9)))
    if (roots >= tip + gap).sum() >= 3 and (roots <= tip - gap).sum() >= 3 and hole <= cfg.loop_hole:
        # meets the body above and below its outer part, with a hole between: a loop
        return _Protrusion("handle", ("handle-like", "protrusion", "side", "loop"), reach, azimuth, tip)
    rise = tip - float(np.median(roots))
    run = float(np.median(e[outer]) - np.median(e[inner]))
    outlet = float(np.percentile(z[outer], 90)) / max(body.top_m, 1e-9)
    rising = run > 0 and float(np.percentile(roots, cfg.spout_roots_below)) < tip and outlet <= cfg.spout_max_height
    if rising and (rise >= cfg.spout_rise * run
                   or (rise >= cfg.spout_gentle_rise * run and outlet >= cfg.spout_outlet_height)):
        return _Protrusion("spout", ("spout-like", "protrusion", "side", "rising"), reach, azimuth, tip)
    flat = ("flat",) if z_span < cfg.flat_grip_height * body.top_m else ()
    return _Protrusion("handle", (*flat, "handle-like", "protrusion", "side", "grip"), reach, azimuth, tip)


def _protrusion_groups(cloud: _Cloud, body: _Body, cfg: PartsConfig) -> list[NDArray[np.bool_]]:
    """Points beyond the wall by ``protrusion_reach`` grown over connected points beyond ``protrusion_grow``.

    Connected groups that reach far enough are merged when their azimuths about the body's
    axis lie within ``merge_angle_deg`` and they come within ``merge_gap`` of the mean radius
    of each other (one handle split by depth dropout); merged groups with fewer than
    ``2 * min_part_points`` points are dropped (stray edge pixels).
    """
    from scipy.spatial import cKDTree

    candidate = (body.excess > body.beyond(cfg.protrusion_grow, cfg.noise_sigmas)) & ~body.above & ~body.open_points
    index = np.flatnonzero(candidate)
    if len(index) < cfg.min_part_points:
        return []
    labels = _components(cloud.xyz[index], cfg.link_spacings * body.spacing_m)
    pieces: list[tuple[float, NDArray[np.int64]]] = []
    for label in np.unique(labels):
        members = index[labels == label]
        if body.excess[members].max() > body.beyond(cfg.protrusion_reach, 2 * cfg.noise_sigmas):
            pieces.append((float(np.angle(np.exp(1j * body.theta[members]).mean())), members))
    merged: list[list[tuple[float, NDArray[np.int64]]]] = []
    near_m = cfg.merge_gap * body.section.mean_radius_m
    for piece in sorted(pieces, key=lambda p: -len(p[1])):
        tree = cKDTree(cloud.xyz[piece[1]])
        for cluster in merged:
            turn = abs(np.degrees(np.angle(np.exp(1j * (piece[0] - cluster[0][0])))))
            close = (float(tree.query(cloud.xyz[m], distance_upper_bound=near_m)[0].min()) <= near_m
                     for _, m in cluster)
            if turn <= cfg.merge_angle_deg and any(close):
                cluster.append(piece)
                break
        else:
            merged.append([piece])
    groups = []
    for cluster in merged:
        members = np.concatenate([m for _, m in cluster])
        if len(members) >= 2 * cfg.min_part_points:
            group = np.zeros(len(cloud.z), bool)
            group[members] = True
            groups.append(group)
    groups.sort(key=lambda m: -int(m.sum()))
    return groups


def _above_structures(cloud: _Cloud, body: _Body, cfg: PartsConfig) -> tuple[list[NDArray[np.bool_]],
                                                                              NDArray[np.bool_]]:
    """Split the points above the body's top into top arches and compact parts of the top.

    A compact piece within ``merge_gap`` of the body's mean radius of an arch is a piece of that
    arch cut off by depth dropout (a bail's post where it meets the bar), not a part of the top:
    left in the top, it put the lid to keep clear right against the handle.
    """
    from scipy.spatial import cKDTree

    index = np.flatnonzero(body.above)
    compact = np.zeros(len(cloud.z), bool)
    arches: list[NDArray[np.bool_]] = []
    if not len(index):
        return arches, compact
    labels = _components(cloud.xyz[index], cfg.link_spacings * body.spacing_m)
    pieces: list[NDArray[np.int64]] = []
    for label in np.unique(labels):
        members = index[labels == label]
        major, minor = _plan_extents(cloud.xyz[members, :2])
        if (len(members) >= cfg.min_part_points and major >= cfg.arch_span * body.diameter_m
                and minor <= cfg.arch_thinness * major):
            group = np.zeros(len(cloud.z), bool)
            group[members] = True
            arches.append(group)
        else:
            pieces.append(members)
    trees = [cKDTree(cloud.xyz[arch]) for arch in arches]
    near_m = cfg.merge_gap * body.section.mean_radius_m
    for members in pieces:
        gaps = [float(tree.query(cloud.xyz[members], distance_upper_bound=near_m)[0].min()) for tree in trees]
        if gaps and min(gaps) <= near_m:
            arches[int(np.argmin(gaps))][members] = True
        else:
            compact[members] = True
    return arches, compact


def _upright(cloud: _Cloud, body: _Body, cfg: PartsConfig) -> tuple[list[NDArray[np.bool_]], list[PartCue]]:
    """Body bands, top, inside, protrusions and arches of an upright object, in that order of IDs."""
    z = cloud.z
    arches, compact = _above_structures(cloud, body, cfg)
    found: list[tuple[NDArray[np.bool_], _Protrusion]] = []
    taken = np.zeros(len(z), bool)
    for group in _protrusion_groups(cloud, body, cfg):
        kind = _classify(group, cloud, body, cfg)
        if kind is not None:
            found.append((group, kind))
            taken |= group
    for group in arches:
        taken |= group
    top = ~taken & ((z >= _top_floor(body, cfg)) | compact)
    inside = ~taken & ~top & body.open_points & (z < cfg.floor_height * body.top_m)
    rest = ~taken & ~top & ~inside
    masks: list[NDArray[np.bool_]] = []
    cues: list[PartCue] = []
    split = cfg.body_split_fraction * body.top_m
    for name, in_band in (("lower body", z < split), ("upper body", z >= split)):
        keep = rest & in_band
        if keep.sum() >= cfg.min_part_points:
            masks.append(_mask_from(cloud.pixels, keep, cloud.image_shape))
            low, high = (float(v) for v in np.percentile(z[keep], [5, 95]))
            cues.append(PartCue(name, tuple(name.split()), body.narrowest_diameter_m(low, high), high,
                                int(keep.sum())))
    if top.sum() >= cfg.min_part_points:
        top_tags = ("top", "open") if body.is_open else ("top", "closed")
        masks.append(_mask_from(cloud.pixels, top, cloud.image_shape))
        cues.append(PartCue("top", top_tags, body.diameter_m, float(np.percentile(z[top], 95)), int(top.sum())))
    if inside.sum() >= cfg.min_part_points:
        masks.append(_mask_from(cloud.pixels, inside, cloud.image_shape))
        cues.append(PartCue("inside", ("inside", "floor", "open"), body.diameter_m,
                            float(np.percentile(z[inside], 95)), int(inside.sum())))
    paired: set[int] = set()
    handles = [i for i, (_, p) in enumerate(found) if p.kind == "handle"]
    if len(handles) == 2 and found[handles[0]][1].pairs_with(found[handles[1]][1], body, cfg):
        paired = set(handles)  # exactly two, opposite, alike: two side handles (three or more: no pair is sure)
    for i, (group, protrusion) in enumerate(found):
        label = {"spout": "spout-like protrusion", "handle": "handle-like protrusion"}[protrusion.kind]
        tags: tuple[str, ...] = protrusion.tags
        if "flat" in tags:
            label = "flat " + label
        if i in paired:
            label, tags = "paired " + label, tags + ("paired",)
        masks.append(_mask_from(cloud.pixels, group, cloud.image_shape))
        cues.append(PartCue(label, tags, protrusion.reach_m, float(np.percentile(z[group], 95)), int(group.sum())))
    for group in arches:
        major, _ = _plan_extents(cloud.xyz[group, :2])
        masks.append(_mask_from(cloud.pixels, group, cloud.image_shape))
        cues.append(PartCue("arched handle-like protrusion", ("arched", "handle-like", "protrusion", "arch", "above"),
                            major, float(np.percentile(z[group], 95)), int(group.sum())))
    return masks, cues


def _top_floor(body: _Body, cfg: PartsConfig) -> float:
    """Lower edge of the ``"top"``: where the section steps in below the body's top (a lid narrower than the
    body), else ``top_band_fraction`` of the top's height below it."""
    edges, scale = body.band_edges, body.scale
    default = body.top_m * (1.0 - cfg.top_band_fraction)
    deepest = body.top_m * (1.0 - cfg.lid_depth)
    for b in range(len(scale) - 1, 0, -1):
        if edges[b + 1] > body.top_m + 1e-9:
            continue
        if edges[b] < deepest:
            break
        if scale[b] <= (1.0 - cfg.lid_step) * scale[b - 1]:
            return float(edges[b])
    return default


def _bands_only(cloud: _Cloud, cfg: PartsConfig) -> tuple[list[NDArray[np.bool_]], list[PartCue]]:
    """Height bands alone, for an upright object without a section model (too few or degenerate points)."""
    z, height = cloud.z, cloud.geometry.height_m
    top = z >= height * (1 - cfg.top_band_fraction)
    split = cfg.body_split_fraction * height
    masks, cues = [], []
    width = cloud.geometry.width_m
    for name, keep in (("lower body", ~top & (z < split)), ("upper body", ~top & (z >= split)), ("top", top)):
        if keep.sum() >= cfg.min_part_points:
            masks.append(_mask_from(cloud.pixels, keep, cloud.image_shape))
            cues.append(PartCue(name, tuple(name.split()), width, float(np.percentile(z[keep], 95)), int(keep.sum())))
    return masks, cues
