"""The files of one fused frame: ``<frame>.json`` and ``<frame>_fusion.png``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lidarcam.fusion.associate import FusionResult


def write_fusion_outputs(
    out_dir: str | Path,
    frame: str,
    frame_of_reference: str,
    image_bgr: np.ndarray,
    result: FusionResult,
) -> tuple[Path, Path]:
    """Write ``OUT/<frame>.json`` (:meth:`FusionResult.to_json`) and ``OUT/<frame>_fusion.png``
    (:func:`fusion_overlay` on the (H, W, 3) uint8 BGR image), each atomically.

    Returns:
        (json path, png path).
    """
    from lidarcam.fusion.figures import fusion_overlay
    from lidarcam.io import write_image, write_json

    out_dir = Path(out_dir)
    json_path = write_json(out_dir / f"{frame}.json", result.to_json(frame, frame_of_reference))
    png_path = write_image(out_dir / f"{frame}_fusion.png", fusion_overlay(image_bgr, result))
    return json_path, png_path
