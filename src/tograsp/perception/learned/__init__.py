"""Learned perception backends loaded from local folders (optional extra ``models``: torch + transformers).

* :class:`~tograsp.perception.learned.grounded_sam.GroundedSamSegmenter` (``object_segmenter``
  ``"grounded-sam"``): an open-vocabulary detector (OWLv2 or Grounding DINO) boxes the parsed
  target object, SAM turns each box into a mask; the tabletop candidates, recorded, when it
  finds nothing.
* :class:`~tograsp.perception.learned.sam_parts.SamPartProposer` (``part_proposer``
  ``"sam-parts"``): SAM masks from a grid of point prompts inside the object mask,
  de-duplicated and labelled with the geometric part cues.
* The detectors (:mod:`~tograsp.perception.learned.detection`) and SAM
  (:mod:`~tograsp.perception.learned.sam`) on their own.

Nothing here downloads: each model is read with ``local_files_only=True`` from a folder
written by ``save_pretrained`` (see :mod:`~tograsp.perception.learned.loading` and
``docs/learned_backends.md``). Importing this package imports neither torch nor transformers;
the image preprocessing is numpy (:mod:`~tograsp.perception.learned.processing`) and only
the tokenizers come from transformers.
"""

from __future__ import annotations

from tograsp.perception.learned.loading import (
    INSTALL_HINT,
    MODEL_SPECS,
    MODELS_ENV,
    default_model_folder,
    model_folder_status,
)

__all__ = ["INSTALL_HINT", "MODEL_SPECS", "MODELS_ENV", "default_model_folder", "model_folder_status"]
