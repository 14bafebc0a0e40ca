"""Vision labelling of overhead frames (config group ``vision``).

Every threshold, kernel and size the segmentation uses is here; pixel sizes
are in pixels of the image as recorded. See docs/labels.md for how each one
enters the collision rule.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from contactguard.section import Section


class VisionConfig(Section):
    # Binarisation: objects (CM, obstacles, a hand) are darker ("dark") or
    # brighter ("bright") than the background; `threshold` is the grey level
    # between them (0..255).
    foreground: Literal["dark", "bright"] = "dark"
    threshold: int = Field(ge=0, le=255)
    # Paper: an erosion, then a dilation, both with small square kernels.
    # A dilation larger than the erosion grows the objects by
    # (dilate_px - erode_px) / 2 pixels, which closes sub-pixel gaps blur opens.
    erode_px: int = Field(ge=1)
    dilate_px: int = Field(ge=1)
    connectivity: Literal[4, 8] = 8
    # Gap cut: a bright ridge narrower than `gap_ridge_px` (white top-hat)
    # rising more than `gap_ridge_grey` above its dark sides, on a pixel
    # brighter than `gap_ridge_min_grey` (above every object's own grey level,
    # so the CM's highlight stripe is never cut), is background: the gap the
    # blur closed. 0 turns the cut off (the paper's plain algorithm).
    gap_ridge_px: int = Field(default=5, ge=0)
    gap_ridge_grey: int = Field(default=10, ge=0, le=255)
    gap_ridge_min_grey: int = Field(default=90, ge=0, le=255)
    # The ridge test runs on the grey image smoothed by a Gaussian of this
    # sigma (px): sensor noise (sigma ~2 grey levels, white) drops ~2.5x while
    # a gap's ridge, already blurred by the lens (sigma ~1 px), loses ~20 %,
    # so a fainter (narrower) gap is found. 0: on the grey image itself.
    gap_smooth_sigma_px: float = Field(default=0.0, ge=0.0, le=3.0)
    # Pixel (x, y) where the CM leaves its mount, as measured in the image. The
    # CM's component is the largest component with a pixel within
    # `base_search_px` of it.
    base_px: tuple[float, float]
    base_search_px: int = Field(default=6, ge=0)
    # A CM component smaller than this means the CM was not found (valid = false).
    min_cm_area_px: int = Field(default=50, ge=1)
    # Any other component at least this large is an obstacle (counted in n_components).
    min_obstacle_area_px: int = Field(default=50, ge=1)
    # The collision rule: an obstacle is wider than the CM. Where a disc of
    # diameter `obstacle_min_width_px` (> the CM's width in pixels) fits in the
    # CM's component (distance transform), that component holds an obstacle:
    # a core of at least `min_core_area_px` such disc centres farther than
    # `base_exclusion_px` from the base (the mount may be drawn wide) is a collision.
    obstacle_min_width_px: int = Field(default=15, ge=3)
    min_core_area_px: int = Field(default=4, ge=1)
    base_exclusion_px: int = Field(default=0, ge=0)
    # Contact point: CM pixels within this distance of the obstacle part.
    contact_band_px: int = Field(default=2, ge=1)
    # Contact location (vision.arclength): the camera's scale, the CM's length
    # (arc lengths are clipped to it; null: not clipped) and the centreline's
    # band of wavefront steps (px) per centroid.
    px_per_mm: float = Field(default=3.0, gt=0)
    cm_length_mm: float | None = Field(default=None, gt=0)
    centreline_band_px: int = Field(default=5, ge=1)
    # A frame that cannot be decoded: stop with an error naming it, or label it
    # invalid and go on (counted in reports/label.json).
    skip_undecodable: bool = False
    # The figure (reports/figures/labels.png): this many clear and collision frames.
    figure_frames: int = Field(default=4, ge=1, le=12)
    # The label stage labels the frames in this many processes, one core each
    # (the labels do not depend on it).
    workers: int = Field(default=1, ge=1)
