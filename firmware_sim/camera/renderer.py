"""Render the world as the robot's camera sees it.

The world is a textured floor (z = 0), the border walls of [x0, x1] x [y0, y1] and obstacles that
are vertical prisms (a closed outline extruded to a height). Everything is projected with the
twin's own optics (`firmware_sim.camera.lens`): a pinhole canvas, resampled through the lens
distortion into the image. Perception back-projects with its own calibrated model; when its
calibration (distortion, mount) differs from the twin's camera, its obstacles come out wrong.

How it is drawn: the floor is sampled per pixel from a tiled texture (inverse perspective mapping
of each pixel centre); the vertical faces are back-face culled, ordered far to near by comparing,
for every pair whose bearing intervals overlap, their ranges along a common bearing (in the plane:
for disjoint segments seen from a point this order is well defined), clipped at the camera's near
plane and filled with `cv2.fillPoly` on a supersampled canvas; the canvas coverage then blends the
faces over the floor, which anti-aliases the edges with their true pixel coverage. Frames: world
(map) x, y on the floor, z up; the robot pose is (x [m], y [m], yaw [rad]).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from robotd.description import CameraModelParams

from ..truth import CameraTruth
from .lens import TwinCamera

FloatArray = NDArray[np.float64]
BGR = tuple[int, int, int]


class RenderParams(BaseModel):
    """Colours (BGR, 0-255), floor texture and sensor noise of the rendered camera image."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    floor_bgr: BGR = (118, 127, 136)
    floor_tile: float = Field(0.5, gt=0.01, description="floor tile edge [m]")
    floor_tile_contrast: float = Field(8.0, ge=0, description="spread of the per-tile brightness [grey levels]")
    floor_grout_darkening: float = Field(18.0, ge=0, description="grout lines darker by [grey levels]")
    floor_grain: float = Field(5.0, ge=0, description="fine texture spread [grey levels]")
    texture_resolution: float = Field(0.01, gt=0, description="floor texture sample spacing [m]")
    texture_period: float = Field(4.0, gt=0, description="the floor texture repeats every [m] (a multiple of floor_tile)")
    obstacle_bgr: BGR = (40, 85, 205)
    wall_bgr: BGR = (150, 105, 60)
    sky_bgr: BGR = (232, 218, 204)
    wall_height: float = Field(1.2, gt=0, description="height of the border walls [m]")
    light_direction: tuple[float, float] = Field((0.6, 0.8), description="horizontal light direction for face shading")
    ambient: float = Field(0.78, gt=0, le=1.0, description="shade of a face turned away from the light")
    noise_sigma: float = Field(2.0, ge=0, description="per-frame sensor noise [grey levels]")
    supersample: int = Field(3, ge=1, le=8, description="faces are filled at this many sub-pixels per pixel edge")
    near: float = Field(0.02, gt=0, description="near clipping plane [m]")
    outline_tolerance: float = Field(
        0.003, ge=0, description="outlines are simplified (Douglas-Peucker) to within this [m]; 0 = as given"
    )


@dataclass(frozen=True)
class SceneView:
    """What the camera looks at, at one instant.

    outlines: closed obstacle outlines in the world [m] ((M,2), the last vertex may repeat the
    first); heights: their heights [m]; pose: robot (x, y, yaw); bounds: (x0, y0, x1, y1) of the
    border walls [m], or None for no walls; colours: optional BGR per obstacle (default: the
    render parameters' obstacle colour).
    """

    outlines: Sequence[FloatArray]
    heights: Sequence[float]
    pose: FloatArray
    bounds: tuple[float, float, float, float] | None = None
    colours: Sequence[BGR] | None = None


@dataclass
class RenderStats:
    """Counters of the last render and since start."""

    faces_drawn: int = 0
    faces_culled: int = 0
    bad_outlines: int = 0
    order_cycles: int = 0
    frames: int = 0
    totals: dict[str, int] = field(default_factory=dict)


def _ccw(outline: FloatArray) -> FloatArray:
    """Outline without a repeated closing vertex, counter-clockwise."""
    if len(outline) > 1 and np.allclose(outline[0], outline[-1]):
        outline = outline[:-1]
    x, y = outline[:, 0], outline[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    return outline[::-1] if area2 < 0 else outline


def _simplify(outline: FloatArray, tolerance: float) -> FloatArray:
    """Closed outline with vertices dropped while it stays within `tolerance` [m] of the original."""
    origin = outline.mean(axis=0)
    local = (outline - origin).astype(np.float32).reshape(-1, 1, 2)
    kept = cv2.approxPolyDP(local, tolerance, True).reshape(-1, 2).astype(np.float64) + origin
    return _ccw(kept) if len(kept) >= 3 else outline


def _shrink_convex(poly: FloatArray, delta: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Move every edge of convex polygons (B,n,2) inward by `delta`; ((B,n,2), (B,) still valid).

    cv2.fillPoly fills every pixel its (rounded) outline touches, which makes a polygon half a
    pixel larger on every side; drawing it shrunk by half a pixel gives the pixels whose centres
    lie inside, i.e. an unbiased coverage once supersampled. Slivers thinner than 2 delta vanish
    (valid False); edges of zero length are tolerated.
    """
    e = np.roll(poly, -1, axis=-2) - poly  # edge i: vertex i -> i+1
    x, y = poly[..., 0], poly[..., 1]
    area2 = (x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y).sum(axis=-1)
    sign = np.sign(area2)[..., None, None]
    length = np.linalg.norm(e, axis=-1, keepdims=True)
    n = sign * np.stack([-e[..., 1], e[..., 0]], axis=-1) / np.maximum(length, 1e-12)  # inward normals
    c = (n * poly).sum(axis=-1) + delta  # offset lines n . q = c
    n_prev, c_prev = np.roll(n, 1, axis=-2), np.roll(c, 1, axis=-1)
    det = n_prev[..., 0] * n[..., 1] - n_prev[..., 1] * n[..., 0]
    ok_det = np.abs(det) > 1e-9
    det_safe = np.where(ok_det, det, 1.0)
    qx = (c_prev * n[..., 1] - c * n_prev[..., 1]) / det_safe
    qy = (n_prev[..., 0] * c - n[..., 0] * c_prev) / det_safe
    # parallel neighbours (or a zero-length edge): move the vertex along the edge's own normal
    fallback = poly + delta * np.where(length > 1e-12, n, np.roll(n, 1, axis=-2))
    out = np.where(ok_det[..., None], np.stack([qx, qy], axis=-1), fallback)
    ox, oy = out[..., 0], out[..., 1]
    area2_new = (ox * np.roll(oy, -1, axis=-1) - np.roll(ox, -1, axis=-1) * oy).sum(axis=-1)
    valid = (np.sign(area2_new) == np.sign(area2)) & (np.abs(area2) > 0) & np.isfinite(out).all(axis=(-1, -2))
    # a vertex must not travel further than the polygon is wide: catches inverted slivers
    moved = np.linalg.norm(out - poly, axis=-1).max(axis=-1)
    valid &= moved < 50.0 * delta
    return out, valid


def _is_convex(poly: FloatArray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    turn = turn[np.abs(turn) > 1e-12]
    return bool(len(turn) and ((turn > 0).all() or (turn < 0).all()))


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _clip_polygon_near(poly: FloatArray, near: float) -> FloatArray:
    """Sutherland-Hodgman clip of an optical-frame polygon (n,3) to z >= near."""
    out: list[FloatArray] = []
    n = len(poly)
    for k in range(n):
        p, q = poly[k], poly[(k + 1) % n]
        p_in, q_in = p[2] >= near, q[2] >= near
        if p_in:
            out.append(p)
        if p_in != q_in:
            t = (near - p[2]) / (q[2] - p[2])
            out.append(p + t * (q - p))
    return np.array(out) if out else np.zeros((0, 3))


def _draw_order(distance: FloatArray, behind: NDArray[np.bool_]) -> tuple[list[int], int]:
    """Far-to-near order of nodes given `behind[i, j]` = i must be drawn before j.

    Kahn's algorithm, farthest ready node first (`distance` [m] breaks ties); a cycle (touching
    or intersecting outlines) is broken at its farthest node. Returns (order, cycles broken).
    """
    s_lo = distance
    n = len(s_lo)
    indeg = behind.sum(axis=0).astype(np.int64)
    done = np.zeros(n, dtype=bool)
    ready = [(-s_lo[i], i) for i in range(n) if indeg[i] == 0]
    heapq.heapify(ready)
    order: list[int] = []
    cycles = 0
    while len(order) < n:
        if not ready:
            cycles += 1
            rest = np.flatnonzero(~done)
            i = int(rest[np.argmax(s_lo[rest])])
            indeg[i] = 0
            heapq.heappush(ready, (-s_lo[i], i))
        _, i = heapq.heappop(ready)
        if done[i]:
            continue
        done[i] = True
        order.append(i)
        succ = np.flatnonzero(behind[i] & ~done)
        indeg[succ] -= 1
        for j in succ[indeg[succ] == 0]:
            heapq.heappush(ready, (-s_lo[j], int(j)))
    return order, cycles


class CameraRenderer:
    """Draws `SceneView`s into BGR uint8 images of the camera's size.

    camera: the simulated camera (a TwinCamera, its CameraTruth, or a description's
    CameraModelParams taken as exact). The faces and the floor are drawn on the camera's pinhole
    canvas (`self.model`), which is then resampled through the lens distortion.
    """

    def __init__(self, camera: TwinCamera | CameraTruth | CameraModelParams, params: RenderParams | None = None,
                 seed: int = 0) -> None:
        if isinstance(camera, CameraModelParams):
            camera = CameraTruth.from_description(camera)
        if isinstance(camera, CameraTruth):
            camera = TwinCamera(camera)
        self.camera = camera
        self.model = camera.canvas
        self.params = params or RenderParams()
        self.rng = np.random.default_rng(seed)
        self.stats = RenderStats()
        self._texture = self._make_texture(np.random.default_rng(seed + 1))
        self._floor_lut()
        self._azimuth_limit = self._image_azimuth_limit()
        p = self.params
        L = np.asarray(p.light_direction, dtype=np.float64)
        self._light = L / (np.linalg.norm(L) or 1.0)

    # --- static parts -----------------------------------------------------------------------
    def _make_texture(self, rng: np.random.Generator) -> NDArray[np.uint8]:
        """The floor's repeating texture: tiles of slightly different brightness, grout, grain."""
        p = self.params
        n = max(8, round(p.texture_period / p.texture_resolution))
        coords = (np.arange(n) + 0.5) * p.texture_resolution
        tiles_per_period = max(1, round(p.texture_period / p.floor_tile))
        tile_idx = np.minimum((coords / p.floor_tile).astype(int), tiles_per_period - 1)
        tile_shade = rng.normal(0.0, p.floor_tile_contrast, (tiles_per_period, tiles_per_period))
        shade = tile_shade[tile_idx[:, None], tile_idx[None, :]]
        frac = (coords / p.floor_tile) % 1.0
        edge = np.minimum(frac, 1.0 - frac) * p.floor_tile  # distance to the nearest grout line [m]
        grout = np.minimum(edge[:, None], edge[None, :]) < 0.006
        shade = shade - p.floor_grout_darkening * grout
        grain = rng.normal(0.0, p.floor_grain, (n, n)).astype(np.float32)
        grain = cv2.GaussianBlur(grain, (0, 0), 1.0) * 2.0
        tex = np.asarray(p.floor_bgr, np.float32)[None, None, :] + (shade.astype(np.float32) + grain)[:, :, None]
        return np.clip(tex + 0.5, 0, 255).astype(np.uint8)  # rows: world y, columns: world x

    def _floor_lut(self) -> None:
        """Ground point in base_link of every pixel centre below the horizon (fixed on the robot)."""
        m = self.model
        vv, uu = np.mgrid[0 : m.height, 0 : m.width]
        uv = np.stack([uu.ravel(), vv.ravel()], axis=1).astype(np.float64)
        xy, hits = m.ground_points(uv, min_depression=1e-4)
        self._floor_hits = hits.reshape(m.height, m.width)
        xy = np.where(hits[:, None], xy, 0.0).reshape(m.height, m.width, 2) / self.params.texture_resolution
        self._lut_x = np.ascontiguousarray(xy[..., 0], dtype=np.float32)
        self._lut_y = np.ascontiguousarray(xy[..., 1], dtype=np.float32)
        self._sky_mask = ~self._floor_hits[:, :, None]
        self._sky = np.asarray(self.params.sky_bgr, np.float32)[None, None, :]

    def _image_azimuth_limit(self) -> float:
        """Largest |bearing| from the camera heading of any ray through the image border [rad]."""
        m = self.model
        u = np.linspace(-0.5, m.width - 0.5, 33)
        v = np.linspace(-0.5, m.height - 0.5, 33)
        border = np.concatenate(
            [
                np.stack([u, np.full_like(u, -0.5)], 1),
                np.stack([u, np.full_like(u, m.height - 0.5)], 1),
                np.stack([np.full_like(v, -0.5), v], 1),
                np.stack([np.full_like(v, m.width - 0.5), v], 1),
            ]
        )
        d = m.pixel_rays_base(border)
        az = np.arctan2(d[:, 1], d[:, 0]) - m.yaw
        az = (az + math.pi) % (2 * math.pi) - math.pi
        return float(np.max(np.abs(az))) + math.radians(2.0)

    # --- per frame --------------------------------------------------------------------------
    def floor_layer(self, pose: ArrayLike) -> NDArray[np.float32]:
        """(H,W,3) float32 floor texture (and sky above the horizon) for a robot pose."""
        p = self.params
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        scale = 1.0 / p.texture_resolution
        # texture pixel coordinates of each pixel's floor point; BORDER_WRAP repeats the texture
        x0 = (x % p.texture_period) * scale - 0.5
        y0 = (y % p.texture_period) * scale - 0.5
        map_x = self._lut_x * np.float32(c) - self._lut_y * np.float32(s) + np.float32(x0)
        map_y = self._lut_x * np.float32(s) + self._lut_y * np.float32(c) + np.float32(y0)
        sampled = cv2.remap(self._texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        floor: NDArray[np.float32] = np.asarray(sampled, dtype=np.float32)
        np.copyto(floor, self._sky, where=self._sky_mask)
        return floor

    def _faces(self, view: SceneView) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.int64]]:
        """All vertical faces: A (F,2), B (F,2), heights (F,), base colour (F,3), owner (F,) (-1: wall)."""
        A, B, H, C, owners = [], [], [], [], []
        obstacle = np.asarray(self.params.obstacle_bgr, np.float64)
        bad = 0
        for i, outline in enumerate(view.outlines):
            q = np.asarray(outline, dtype=np.float64)
            h = float(view.heights[i]) if i < len(view.heights) else float("nan")
            if q.ndim != 2 or q.shape[1] != 2 or not np.isfinite(q).all() or not (math.isfinite(h) and h > 0):
                bad += 1
                continue
            q = _ccw(q)
            if self.params.outline_tolerance > 0 and len(q) > 8:
                q = _simplify(q, self.params.outline_tolerance)
            if len(q) < 3:
                bad += 1
                continue
            A.append(q)
            B.append(np.roll(q, -1, axis=0))
            H.append(np.full(len(q), h))
            colour = obstacle
            if view.colours is not None and i < len(view.colours):
                colour = np.asarray(view.colours[i], np.float64)
            C.append(np.repeat(colour[None], len(q), 0))
            owners.append(np.full(len(q), i))
        if view.bounds is not None:
            x0, y0, x1, y1 = view.bounds
            cw = np.array([[x0, y0], [x0, y1], [x1, y1], [x1, y0]], dtype=np.float64)  # interior on the right
            A.append(cw)
            B.append(np.roll(cw, -1, axis=0))
            H.append(np.full(4, self.params.wall_height))
            C.append(np.repeat(np.asarray(self.params.wall_bgr, np.float64)[None], 4, 0))
            owners.append(np.full(4, -1))
        self.stats.bad_outlines = bad
        if not A:
            z = np.zeros((0, 2))
            return z, z, np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        return (np.concatenate(A), np.concatenate(B), np.concatenate(H), np.concatenate(C),
                np.concatenate(owners).astype(np.int64))

    def render(self, view: SceneView, noise: bool = True) -> NDArray[np.uint8]:
        """Draw one frame: (H,W,3) BGR uint8."""
        m, p = self.model, self.params
        pose = np.asarray(view.pose, dtype=np.float64)
        floor = self.floor_layer(pose)
        R_wo, t_wo = m.camera_pose_world(pose)
        cam_xy = t_wo[:2]
        heading = float(pose[2]) + m.yaw
        fwd = np.array([math.cos(heading), math.sin(heading)])
        left = np.array([-fwd[1], fwd[0]])

        A, B, H, C, owner = self._faces(view)
        n_all = len(A)
        # back faces: the camera must be on the outer (right-hand) side of a counter-clockwise edge
        visible = _cross(B - A, cam_xy - A) < 0
        # in the plane, relative to the camera heading: clip to the half-plane ahead for bearings
        a = np.stack([(A - cam_xy) @ fwd, (A - cam_xy) @ left], axis=1)
        b = np.stack([(B - cam_xy) @ fwd, (B - cam_xy) @ left], axis=1)
        f_min = 0.01
        visible &= (a[:, 0] > f_min) | (b[:, 0] > f_min)
        df = b[:, 0] - a[:, 0]
        t_cross = (f_min - a[:, 0]) / np.where(np.abs(df) > 1e-12, df, 1.0)
        crossing = a + t_cross[:, None] * (b - a)
        a_c = np.where((a[:, 0] < f_min)[:, None], crossing, a)
        b_c = np.where((b[:, 0] < f_min)[:, None], crossing, b)
        az_a = np.arctan2(a_c[:, 1], a_c[:, 0])
        az_b = np.arctan2(b_c[:, 1], b_c[:, 0])
        lo, hi = np.minimum(az_a, az_b), np.maximum(az_a, az_b)
        visible &= (hi > -self._azimuth_limit) & (lo < self._azimuth_limit)
        idx = np.flatnonzero(visible)
        self.stats.faces_culled = n_all - len(idx)

        canvas, coverage, rows, cols = self._draw_faces(view, idx, A, B, H, C, owner, a_c, b_c, lo, hi, R_wo, t_wo)
        image = floor
        if rows[1] > rows[0] and cols[1] > cols[0]:
            # blend the faces over the floor by their coverage, only where something was drawn
            s = p.supersample
            (r0, r1), (c0, c1) = rows, cols
            hr_canvas = canvas[r0 * s : r1 * s, c0 * s : c1 * s]
            hr_cover = coverage[r0 * s : r1 * s, c0 * s : c1 * s]
            if s > 1:
                size = (c1 - c0, r1 - r0)
                canvas_f = cv2.resize(hr_canvas, size, interpolation=cv2.INTER_AREA).astype(np.float32)
                alpha = cv2.resize(hr_cover, size, interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
            else:
                canvas_f = hr_canvas.astype(np.float32)
                alpha = hr_cover.astype(np.float32) / 255.0
            roi = image[r0:r1, c0:c1]
            roi *= (1.0 - alpha)[:, :, None]
            roi += canvas_f
        cam = self.camera
        if cam.map_x is not None and cam.map_y is not None:
            image = np.asarray(cv2.remap(image, cam.map_x, cam.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), dtype=np.float32)
        if noise and p.noise_sigma > 0:
            grain = self.rng.standard_normal(image.shape, dtype=np.float32)
            grain *= np.float32(p.noise_sigma)
            image += grain
        self.stats.frames += 1
        for k in ("faces_drawn", "faces_culled", "bad_outlines", "order_cycles"):
            self.stats.totals[k] = self.stats.totals.get(k, 0) + getattr(self.stats, k)
        image += 0.5
        np.clip(image, 0.0, 255.0, out=image)
        return image.astype(np.uint8)

    def _draw_faces(self, view, idx, A, B, H, C, owner, a_c, b_c, lo, hi, R_wo, t_wo):
        """Order and fill the faces `idx` (and visible caps) on the supersampled canvas.

        Returns (canvas BGR, coverage, (row0, row1), (col0, col1)): the canvas and its coverage
        at `supersample` x the image size, and the image rows and columns anything was drawn in.
        """
        m, p = self.model, self.params
        s = p.supersample
        canvas = np.zeros((m.height * s, m.width * s, 3), np.uint8)
        coverage = np.zeros((m.height * s, m.width * s), np.uint8)
        self.stats.faces_drawn = 0
        self.stats.order_cycles = 0
        if len(idx) == 0:
            return canvas, coverage, (0, 0), (0, 0)
        A, B, H, C, owner = A[idx], B[idx], H[idx], C[idx], owner[idx]
        a_c, b_c, lo, hi = a_c[idx], b_c[idx], lo[idx], hi[idx]
        F = len(idx)

        # pairwise occlusion: compare ranges along the middle bearing of each overlap
        lo_m = np.maximum(lo[:, None], lo[None, :])
        hi_m = np.minimum(hi[:, None], hi[None, :])
        overlap = hi_m - lo_m > 1e-9
        np.fill_diagonal(overlap, False)
        mid = 0.5 * (lo_m + hi_m)
        u = np.stack([np.cos(mid), np.sin(mid)], axis=-1)  # (F,F,2)
        d = b_c - a_c
        with np.errstate(divide="ignore", invalid="ignore"):
            rng_i = _cross(a_c[:, None, :], d[:, None, :]) / _cross(u, d[:, None, :])  # face i on bearing ij
        rng_j = rng_i.T  # face j on the same bearing (mid is symmetric)
        behind = overlap & (rng_i > rng_j + 1e-9)  # behind[i, j]: i is farther, draw i first
        dist_key = np.minimum(np.hypot(*a_c.T), np.hypot(*b_c.T))

        # caps (tops) of obstacles lower than the camera: ordered like their obstacle's faces
        cam_h = float(t_wo[2])
        cap_owners = [int(o) for o in np.unique(owner[owner >= 0])
                      if cam_h > float(view.heights[int(o)]) + 1e-6]
        if cap_owners:
            n_caps = len(cap_owners)
            big = np.zeros((F + n_caps, F + n_caps), dtype=bool)
            big[:F, :F] = behind
            key = np.concatenate([dist_key, np.zeros(n_caps)])
            for k, o in enumerate(cap_owners):
                mine = np.flatnonzero(owner == o)
                c = F + k
                big[:F, c] = behind[:, mine].any(axis=1)  # what is behind my faces is behind my cap
                big[c, :F] = behind[mine, :].any(axis=0)  # what my faces hide behind, my cap hides too
                big[mine, c] = True
                big[c, mine] = False
                key[c] = dist_key[mine].min()
            behind, dist_key = big, key
        order, cycles = _draw_order(dist_key, behind)
        self.stats.order_cycles = cycles

        # geometry in the optical frame
        n2 = np.stack([B[:, 1] - A[:, 1], A[:, 0] - B[:, 0]], axis=1)  # outward normals (CCW)
        n2 /= np.linalg.norm(n2, axis=1, keepdims=True) + 1e-12
        shade = p.ambient + (1.0 - p.ambient) * np.clip(n2 @ self._light, 0.0, 1.0)
        zeros = np.zeros(F)
        quads = np.stack(
            [np.column_stack([A, zeros]), np.column_stack([B, zeros]),
             np.column_stack([B, H]), np.column_stack([A, H])], axis=1
        )  # (F,4,3) world
        quads_o = (quads - t_wo) @ R_wo
        # project every face that needs no clipping at once
        clip = (quads_o[:, :, 2] < p.near).any(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(clip[:, None], 1.0, quads_o[:, :, 2])
            uv_all = np.stack([m.fx * quads_o[:, :, 0] / z + m.cx, m.fy * quads_o[:, :, 1] / z + m.cy], axis=-1)
        hr_all = (s * (uv_all + 0.5) - 0.5) * 16.0  # supersampled pixel coordinates, 4 fractional bits
        hr_all, hr_ok = _shrink_convex(hr_all, 0.5 * 16.0)
        colours = [tuple(float(v) for v in c) for c in C * shade[:, None]]
        drawn_boxes: list[FloatArray] = []
        for node in order:
            if node < F and not clip[node]:
                if not hr_ok[node]:
                    continue
                uv = uv_all[node]
                hr = hr_all[node]
                colour = colours[node]
            else:
                if node < F:
                    poly_o = quads_o[node]
                    colour = colours[node]
                else:
                    o = cap_owners[node - F]
                    outline = _ccw(np.asarray(view.outlines[o], dtype=np.float64))
                    poly_w = np.column_stack([outline, np.full(len(outline), float(view.heights[o]))])
                    poly_o = (poly_w - t_wo) @ R_wo
                    base = p.obstacle_bgr
                    if view.colours is not None and o < len(view.colours):
                        base = view.colours[o]
                    colour = tuple(float(v) for v in np.minimum(np.asarray(base, np.float64) * 1.15, 255.0))
                if (poly_o[:, 2] < p.near).any():
                    poly_o = _clip_polygon_near(poly_o, p.near)
                    if len(poly_o) < 3:
                        continue
                uv, _ = m.project_optical(poly_o, near=0.0)
                hr = (s * (uv + 0.5) - 0.5) * 16.0
                if _is_convex(hr):
                    shrunk, ok = _shrink_convex(hr[None], 0.5 * 16.0)
                    if not ok[0]:
                        continue
                    hr = shrunk[0]
            lo_uv, hi_uv = uv.min(axis=0), uv.max(axis=0)
            if hi_uv[0] < -0.5 or hi_uv[1] < -0.5 or lo_uv[0] > m.width - 0.5 or lo_uv[1] > m.height - 0.5:
                continue
            drawn_boxes.append(np.concatenate([lo_uv, hi_uv]))
            pts = np.round(np.clip(hr, -2.0e7, 2.0e7)).astype(np.int32)
            cv2.fillPoly(canvas, [pts], colour, lineType=cv2.LINE_8, shift=4)
            cv2.fillPoly(coverage, [pts], 255, lineType=cv2.LINE_8, shift=4)
        self.stats.faces_drawn = len(drawn_boxes)
        if drawn_boxes:
            boxes = np.array(drawn_boxes)
            u_lo, v_lo = boxes[:, 0].min(), boxes[:, 1].min()
            u_hi, v_hi = boxes[:, 2].max(), boxes[:, 3].max()
        if self.stats.faces_drawn == 0:
            return canvas, coverage, (0, 0), (0, 0)
        rows = (max(0, math.floor(v_lo)), min(m.height, math.ceil(v_hi) + 1))
        cols = (max(0, math.floor(u_lo)), min(m.width, math.ceil(u_hi) + 1))
        return canvas, coverage, rows, cols
