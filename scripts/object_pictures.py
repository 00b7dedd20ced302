"""Render docs/objects/<family>.png: one strip per object family (rgb | part mask | depth).

Run:  .venv/bin/python scripts/object_pictures.py [--out docs/objects] [--seed 0]

Each strip is a 240x180 crop around the object of the angled camera, scaled to 240x180 per
panel (720x180 in all), from a single-object scene of that family.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

from tograsp.sim.commands import colorize_depth, colorize_parts
from tograsp.sim.objects import object_families
from tograsp.sim.world import SceneConfig, SimWorld


def crop_box(mask: np.ndarray, aspect: float = 4 / 3, margin: float = 0.25) -> tuple[int, int, int, int]:
    """A box of the given aspect around the True pixels, grown by ``margin``, inside the image."""
    h, w = mask.shape
    v, u = np.nonzero(mask)
    if len(v) == 0:
        return 0, 0, w, h
    cu, cv = (u.min() + u.max()) / 2, (v.min() + v.max()) / 2
    half_h = max((v.max() - v.min()) / 2, (u.max() - u.min()) / 2 / aspect) * (1 + margin) + 4
    half_w = half_h * aspect
    left, top = int(max(0, cu - half_w)), int(max(0, cv - half_h))
    return left, top, int(min(w, cu + half_w)), int(min(h, cv + half_h))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/objects")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for family in object_families():
        with SimWorld.from_seed(args.seed, family, scene=SceneConfig(family=family)) as world:
            render = world.render("angled")
        obs, truth = render.observation, render.ground_truth
        box = crop_box(truth.instance_mask > 0)
        panels = [obs.rgb, colorize_parts(truth.part_mask, obs.rgb), colorize_depth(obs.depth_m)]
        strip = Image.new("RGB", (720, 180))
        for i, panel in enumerate(panels):
            strip.paste(Image.fromarray(panel).crop(box).resize((240, 180)), (240 * i, 0))
        strip.save(out / f"{family}.png", optimize=True)
        print(f"wrote {out / f'{family}.png'}")


if __name__ == "__main__":
    main()
