"""Camera frame -> obstacle points on the floor (inverse perspective mapping).

For each image column, the lowest pixel below the horizon that is not floor (with at least
`min_run` non-floor pixels above it, so specks do not count) is where the nearest obstacle in
that direction stands on the floor. With `subpixel`, the edge is located to a fraction of a
pixel: across a few rows around it, each pixel's colour is projected onto the line from the floor
colour to the obstacle colour just above, which gives how much of the pixel the obstacle covers;
the covered fractions add up to the edge row. The edge pixel is back-projected onto the floor
(z = 0) with the camera model and moved into the world frame with the robot pose. The
floor seen free in front of the camera comes out as a polygon (for trackers that forget what is
no longer seen where it should be). Outputs are world-frame metres.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from .camera_model import CameraModel, transform_points_to_world
from .floor_segmentation import FloorSegmentationParams, FloorSegmenter

FloatArray = NDArray[np.float64]


class CameraPerceptionParams(BaseModel):
    """How camera frames become floor points."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    max_range: float = Field(5.0, gt=0, description="points farther than this from the camera are dropped [m]")
    min_run: int = Field(4, ge=1, le=32, description="non-floor pixels stacked above a contact for it to count [px]")
    subpixel: bool = Field(True, description="locate the floor contact to a fraction of a pixel")
    subpixel_half_window: int = Field(2, ge=1, le=4, description="rows either side of the edge that are blended [px]")
    visible_rays: int = Field(33, ge=3, le=1024, description="vertices along the far side of the visible polygon")
    segmentation: FloorSegmentationParams = FloorSegmentationParams()


EDGE_COLUMNS = 1  # contacts this close to the image's side (in columns) are at the view's edge


def _empty_points() -> FloatArray:
    return np.zeros((0, 2))


@dataclass(frozen=True)
class CameraDetection:
    """Floor contacts seen in one frame, world frame [m].

    points (N,2): where something that is not floor meets the floor; columns (N,): image column
    of each; ranges (N,): distance from the camera's floor point [m]; clipped (N,): the contact is
    below the image's bottom edge, so the obstacle is at most this far; edge (N,): the contact is
    clipped or in one of the image's outermost columns, so its obstacle may go on beyond the view;
    visible (M,2): polygon of
    the floor seen free (from the nearest visible floor out to each contact or to max_range);
    camera_xy (2,): the camera's floor point; reason: why the frame gave nothing ("" if it was used).
    """

    points: FloatArray = field(default_factory=_empty_points)
    columns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    ranges: FloatArray = field(default_factory=lambda: np.zeros(0))
    clipped: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    edge: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    visible: FloatArray = field(default_factory=_empty_points)
    camera_xy: FloatArray = field(default_factory=lambda: np.full(2, np.nan))
    reason: str = ""


def _check_finite_model(model: CameraModel) -> None:
    """Raise ValueError for a camera model with a non-finite number (a NaN mount makes every
    floor point NaN: a camera that silently sees nothing)."""
    params = getattr(model, "params", None)
    values = params.model_dump() if params is not None and hasattr(params, "model_dump") else {}
    bad = {k: v for k, v in values.items() if isinstance(v, float) and not math.isfinite(v)}
    if bad:
        raise ValueError(f"camera model: every value must be finite, got {bad}")


class CameraObstacleDetector:
    """Turns camera frames into `CameraDetection`s; keeps counters of what it rejected."""

    def __init__(self, model: CameraModel, params: CameraPerceptionParams | None = None) -> None:
        _check_finite_model(model)
        self.model = model
        self.params = params or CameraPerceptionParams()
        self.segmenter = FloorSegmenter(self.params.segmentation)
        self.counters: Counter[str] = Counter()
        m = model
        self.first_row = int(min(m.height, max(0, math.floor(m.horizon_row) + 2)))
        cols = np.arange(m.width, dtype=np.float64)
        self._near_base, _ = m.ground_points(np.column_stack([cols, np.full(m.width, m.height - 0.5)]))
        far_row = min(m.height - 0.5, max(self.first_row, m.horizon_row + 0.5))
        self._far_base, far_ok = m.ground_points(np.column_stack([cols, np.full(m.width, far_row)]))
        if not far_ok.all():  # the row just below the horizon reaches the floor (by construction)
            self._far_base = np.where(far_ok[:, None], self._far_base, self._near_base)
        self.last_not_floor: NDArray[np.bool_] | None = None

    # ------------------------------------------------------------------------------------------
    def detect(self, image: NDArray[np.uint8], pose: ArrayLike) -> CameraDetection:
        """One BGR frame of the model's size and the robot pose (x, y, yaw) when it was taken."""
        m, p = self.model, self.params
        self.counters["frames"] += 1
        pose_arr = np.asarray(pose, dtype=np.float64).reshape(-1)
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.shape != (m.height, m.width, 3):
            shape = getattr(image, "shape", None)
            self.counters["bad_frame"] += 1
            return CameraDetection(reason=f"frame of shape {shape} is not a {m.height}x{m.width}x3 uint8 BGR image")
        if pose_arr.size < 3 or not np.isfinite(pose_arr[:3]).all():
            self.counters["bad_pose"] += 1
            return CameraDetection(reason=f"pose {pose_arr.tolist()} is not a finite (x, y, yaw)")
        pose_arr = pose_arr[:3]

        not_floor = self.segmenter.segment(image, self.first_row)
        self.last_not_floor = not_floor
        k = p.min_run
        if k > 1:
            run = cv2.erode(not_floor.view(np.uint8), np.ones((k, 1), np.uint8), anchor=(0, k - 1),
                            borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
        else:
            run = not_floor
        rev = run[::-1]
        has = rev.any(axis=0)
        v_b = (m.height - 1) - np.argmax(rev, axis=0)  # lowest obstacle row of each column
        cols = np.flatnonzero(has)
        rows = v_b[cols]
        # a contact is the image of a floor curve: the boundary runs across the column, so the
        # neighbouring columns are obstacle just above it too. Where it is steep (more than a row
        # per column), the column crosses a vertical silhouette edge above the floor, whose
        # back-projection would lie far behind it.
        above = np.maximum(rows - 1, 0)
        left_ok = (cols == 0) | not_floor[above, np.maximum(cols - 1, 0)]
        right_ok = (cols == m.width - 1) | not_floor[above, np.minimum(cols + 1, m.width - 1)]
        across = left_ok & right_ok
        self.counters["silhouette_edges"] += int((~across).sum())
        cols, rows = cols[across], rows[across]
        # a floor curve spans neighbouring columns; a lone contact is a silhouette edge that
        # slipped through (JPEG colour bleeds a pixel sideways) or an object below the resolution
        kept = np.zeros(m.width + 2, dtype=bool)
        kept[cols + 1] = True
        lone = ~(kept[cols] | kept[cols + 2])
        self.counters["lone_contacts"] += int(lone.sum())
        cols, rows = cols[~lone], rows[~lone]
        clipped = rows >= m.height - 1
        edge = rows + 0.5
        if p.subpixel and len(cols):
            edge = self._subpixel_edges(image, cols, rows, edge)
        edge = np.where(clipped, m.height - 0.5, edge)

        _, cam_t = m.camera_pose_world(pose_arr)
        cam_xy = cam_t[:2]
        base, hits = m.ground_points(np.column_stack([cols.astype(np.float64), edge]))
        rng = np.hypot(base[:, 0] - m.t_base[0], base[:, 1] - m.t_base[1])
        keep = hits & (rng <= p.max_range)
        self.counters["contacts"] += int(keep.sum())
        self.counters["beyond_range"] += int((hits & ~keep).sum())

        # the floor seen free: near edge of the image out to each contact (or max_range)
        ray_cols = np.unique(np.linspace(0, m.width - 1, p.visible_rays).round().astype(int))
        far = self._far_points(ray_cols, p.max_range)
        contact_at = np.full((m.width, 2), np.nan)
        contact_at[cols[keep]] = base[keep]
        sel = np.isfinite(contact_at[ray_cols, 0])
        far[sel] = contact_at[ray_cols[sel]]
        visible_base = np.concatenate([self._near_base[ray_cols], far[::-1]])

        return CameraDetection(
            points=transform_points_to_world(base[keep], pose_arr),
            columns=cols[keep].astype(np.int64),
            ranges=rng[keep],
            clipped=clipped[keep],
            edge=(clipped | (cols <= EDGE_COLUMNS) | (cols >= m.width - 1 - EDGE_COLUMNS))[keep],
            visible=transform_points_to_world(visible_base, pose_arr),
            camera_xy=cam_xy,
        )

    # ------------------------------------------------------------------------------------------
    def _subpixel_edges(self, image: NDArray[np.uint8], cols: NDArray[np.int64], rows: NDArray[np.int64],
                        edge: FloatArray) -> FloatArray:
        """Edge rows from the obstacle's coverage of the pixels around each contact."""
        m, p = self.model, self.params
        w = p.subpixel_half_window
        ok = (rows - w - 1 >= self.first_row) & (rows + w + 1 <= m.height - 1)
        if not ok.any():
            return edge
        c, r = cols[ok], rows[ok]
        img = image.astype(np.float32)
        obstacle = img[r - w - 1, c]  # (n,3): colour just above the window, inside the run
        floor = img[r + w + 1, c]  # (n,3): colour just below the window
        # below the contact the floor's own colour from the model is steadier than one textured pixel
        floor_model = self.segmenter.model_bgr()
        floor = 0.5 * floor + 0.5 * floor_model[None, :]
        # all three channels: JPEG keeps brightness at full resolution and colour at half, so
        # dropping the grey component (insensitive to floor brightness) loses more than it gains
        span = obstacle - floor
        span2 = np.einsum("ij,ij->i", span, span)
        offsets = np.arange(-w, w + 1)
        window = img[r[:, None] + offsets[None, :], c[:, None]] - floor[:, None, :]  # (n, 2w+1, 3)
        with np.errstate(divide="ignore", invalid="ignore"):
            cover = np.einsum("ikj,ij->ik", window, span) / span2[:, None]
        cover = np.clip(cover, 0.0, 1.0)
        refined = (r - w - 0.5) + cover.sum(axis=1)
        good = span2 > 15.0**2
        out = edge.copy()
        idx = np.flatnonzero(ok)
        out[idx[good]] = refined[good]
        self.counters["subpixel_fallback"] += int((~good).sum())
        return out

    def _far_points(self, ray_cols: NDArray[np.int64], radius: float) -> FloatArray:
        """base_link floor points at `radius` from the camera along each column's floor line."""
        m = self.model
        p0 = self._near_base[ray_cols]
        d = self._far_base[ray_cols] - p0
        d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-12
        o = p0 - m.t_base[:2]
        b = np.einsum("ij,ij->i", o, d)
        c = np.einsum("ij,ij->i", o, o) - radius * radius
        t = -b + np.sqrt(np.maximum(b * b - c, 0.0))
        return p0 + np.maximum(t, 0.0)[:, None] * d
