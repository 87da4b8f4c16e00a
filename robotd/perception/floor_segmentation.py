"""Floor segmentation: which pixels below the horizon are floor, by colour.

The floor model is a colour in CIE Lab (OpenCV's 8-bit scaling: L, a, b in 0..255, neutral a = b
= 128) with tolerances. It is learned from the bottom rows of each frame, which the camera mount
makes the floor just ahead of the robot, with a median and a median absolute deviation that shrug
off a stray obstacle there, and smoothed over frames. A learned colour that strays too far from
the configured prior (an obstacle filling the reference rows) is not taken: the model is held.
Brightness (L) is allowed a wide band because floors carry texture, joints and shading, while
chroma (a, b) is held tight: obstacles are told from the floor mostly by colour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field


class FloorSegmentationParams(BaseModel):
    """Floor colour model and tolerances (Lab, OpenCV 8-bit scale)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    mode: Literal["adaptive", "fixed"] = Field("adaptive", description="adaptive: learn from the bottom rows")
    prior_bgr: tuple[int, int, int] = Field((118, 127, 136), description="expected floor colour (BGR)")
    reference_rows: float = Field(0.1, gt=0, le=0.5, description="bottom fraction of the image used to learn the floor")
    reference_columns: float = Field(0.6, gt=0, le=1.0, description="central fraction of the columns used to learn")
    adapt_rate: float = Field(0.3, gt=0, le=1.0, description="weight of a new frame's floor colour")
    max_prior_chroma_shift: float = Field(20.0, gt=0, description="a learned floor further than this from the prior in a, b is rejected")
    chroma_tolerance: float = Field(9.0, gt=0, description="|a - a0| and |b - b0| up to this are floor")
    chroma_sigmas: float = Field(4.0, gt=0, description="tolerance grows to this many robust spreads of the reference")
    lightness_below: float = Field(70.0, gt=0, description="L down to L0 - this is floor (shade, joints)")
    lightness_above: float = Field(70.0, gt=0, description="L up to L0 + this is floor (highlights)")
    opening: int = Field(3, ge=1, le=9, description="side of the square opening that removes speckles [px]; 1 = off")


@dataclass
class FloorModel:
    """Current floor colour (L, a, b) and chroma tolerance."""

    lab: NDArray[np.float64]
    chroma_tolerance: float
    learned_frames: int = 0
    held_frames: int = 0


def bgr_to_lab(bgr: tuple[int, int, int]) -> NDArray[np.float64]:
    """One BGR colour -> (L, a, b) on OpenCV's 8-bit scale."""
    px = np.array([[bgr]], dtype=np.uint8)
    return cv2.cvtColor(px, cv2.COLOR_BGR2Lab)[0, 0].astype(np.float64)


class FloorSegmenter:
    """Per frame: update the floor model (adaptive mode), then mark the non-floor pixels."""

    def __init__(self, params: FloorSegmentationParams | None = None) -> None:
        self.params = params or FloorSegmentationParams()
        self.prior_lab = bgr_to_lab(self.params.prior_bgr)
        self.model = FloorModel(self.prior_lab.copy(), self.params.chroma_tolerance)

    def _learn(self, lab: NDArray[np.uint8]) -> None:
        p = self.params
        h, w = lab.shape[:2]
        rows = max(1, round(h * p.reference_rows))
        c_half = max(1, round(w * p.reference_columns / 2))
        ref = lab[h - rows :, w // 2 - c_half : w // 2 + c_half].reshape(-1, 3).astype(np.float64)
        med = np.median(ref, axis=0)
        mad = 1.4826 * np.median(np.abs(ref - med), axis=0)
        if np.max(np.abs(med[1:] - self.prior_lab[1:])) > p.max_prior_chroma_shift:
            self.model.held_frames += 1
            return
        k = p.adapt_rate if self.model.learned_frames else 1.0
        self.model.lab = (1.0 - k) * self.model.lab + k * med
        tol = max(p.chroma_tolerance, p.chroma_sigmas * float(np.max(mad[1:])))
        self.model.chroma_tolerance = (1.0 - k) * self.model.chroma_tolerance + k * tol
        self.model.learned_frames += 1

    def model_bgr(self) -> NDArray[np.float32]:
        """The floor model's colour as BGR (3,) float32."""
        lab = np.clip(np.round(self.model.lab), 0, 255).astype(np.uint8).reshape(1, 1, 3)
        return cv2.cvtColor(lab, cv2.COLOR_Lab2BGR)[0, 0].astype(np.float32)

    def segment(self, image_bgr: NDArray[np.uint8], first_row: int = 0) -> NDArray[np.bool_]:
        """(H,W,3) BGR uint8 -> (H,W) bool, True where the pixel is NOT floor.

        Rows above `first_row` (e.g. above the horizon) are returned False (not examined).
        """
        p = self.params
        h = image_bgr.shape[0]
        first_row = int(np.clip(first_row, 0, h))
        not_floor = np.zeros(image_bgr.shape[:2], dtype=bool)
        if first_row >= h:
            return not_floor
        lab = np.asarray(cv2.cvtColor(image_bgr[first_row:], cv2.COLOR_BGR2Lab), dtype=np.uint8)
        if p.mode == "adaptive":
            self._learn(lab)
        L0, a0, b0 = self.model.lab
        t = self.model.chroma_tolerance
        lower = np.array([max(0.0, L0 - p.lightness_below), max(0.0, a0 - t), max(0.0, b0 - t)])
        upper = np.array([min(255.0, L0 + p.lightness_above), min(255.0, a0 + t), min(255.0, b0 + t)])
        floor = cv2.inRange(lab, np.floor(lower), np.ceil(upper))
        if p.opening > 1:
            kernel = np.ones((p.opening, p.opening), np.uint8)
            floor = cv2.morphologyEx(floor, cv2.MORPH_CLOSE, kernel)  # closes speckles in the floor
        not_floor[first_row:] = floor == 0
        return not_floor
