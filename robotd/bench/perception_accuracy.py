"""Camera perception accuracy: obstacle centre and radius error against ground truth, by range.

Each case renders one obstacle (a cylinder, or a square prism at a random yaw) with the camera
twin's renderer at a known range and bearing from the camera, passes the frame through a JPEG
round trip (as the MJPEG stream does), runs the camera perception (floor segmentation -> floor
contacts -> `fit_circles` with the camera as viewpoint) and matches the fitted circle nearest to
the true centre. Range is from the camera's floor point to the obstacle's centre [m]. A case
counts as detected when a circle lies within (true radius + 0.5 m) of the true centre.

    python -m robotd.bench.perception_accuracy                  # 320 x 240, the default camera
    python -m robotd.bench.perception_accuracy --width 640 --json results.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from firmware_sim.camera.renderer import CameraRenderer, RenderParams, SceneView
from robotd.description import CameraModelParams
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector, CameraPerceptionParams
from robotd.perception.clustering import fit_circles

DEFAULT_RANGES = tuple(float(r) for r in np.arange(1.0, 6.01, 0.5))
DEFAULT_SIZES = (0.2, 0.35, 0.5)
DEFAULT_BEARINGS = (-0.6, -0.3, 0.0, 0.3, 0.6)


@dataclass(frozen=True)
class Case:
    """One rendered obstacle: shape 'circle' (size = radius) or 'box' (size = half side) [m];
    range from the camera's floor point to the centre [m]; bearing from the optical axis [rad]."""

    shape: str
    size: float
    range: float
    bearing: float
    seed: int


@dataclass
class CaseResult:
    case: Case
    detected: bool
    centre_error: float  # [m], NaN when not detected
    radius_error: float  # fitted - true [m] (true: the radius, or the box's circumradius)
    circles: int  # circles fitted in the frame
    points: int  # floor contacts in the frame
    perception_ms: float


def _outline(case: Case, centre: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    if case.shape == "circle":
        a = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
        return centre + case.size * np.stack([np.cos(a), np.sin(a)], axis=1), case.size
    yaw = rng.uniform(0.0, math.pi / 2)
    s = case.size
    local = np.array([[-s, -s], [s, -s], [s, s], [-s, s]])
    c, sn = math.cos(yaw), math.sin(yaw)
    return centre + local @ np.array([[c, sn], [-sn, c]]), s * math.sqrt(2.0)


def run_case(case: Case, model: CameraModel, renderer: CameraRenderer, params: CameraPerceptionParams, *,
             jpeg_quality: int = 85, cluster_distance: float = 0.25, max_circle_radius: float = 1.0,
             use_viewpoint: bool = True) -> CaseResult:
    """Render, perceive and score one case."""
    rng = np.random.default_rng(case.seed)
    pose = np.array([10.0 + rng.uniform(-1, 1), 10.0 + rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)])
    _, cam_t = model.camera_pose_world(pose)
    heading = pose[2] + model.yaw + case.bearing
    centre = cam_t[:2] + case.range * np.array([math.cos(heading), math.sin(heading)])
    outline, true_radius = _outline(case, centre, rng)
    image = renderer.render(SceneView([outline], [0.6], pose))
    if jpeg_quality < 100:
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
        decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
        if decoded is None:
            raise RuntimeError(f"JPEG round trip at quality {jpeg_quality} failed")
        image = np.asarray(decoded, dtype=np.uint8)
    detector = CameraObstacleDetector(model, params)
    t0 = time.perf_counter()
    det = detector.detect(image, pose)
    centres, radii = fit_circles(det.points, cluster_distance=cluster_distance, max_circle_radius=max_circle_radius,
                                 viewpoint=det.camera_xy if use_viewpoint else None)
    ms = (time.perf_counter() - t0) * 1e3
    if len(radii):
        d = np.linalg.norm(centres - centre, axis=1)
        k = int(np.argmin(d))
        if d[k] <= true_radius + 0.5:
            return CaseResult(case, True, float(d[k]), float(radii[k] - true_radius), len(radii), len(det.points), ms)
    return CaseResult(case, False, math.nan, math.nan, len(radii), len(det.points), ms)


def run(*, width: int = 320, ranges: Sequence[float] = DEFAULT_RANGES, sizes: Sequence[float] = DEFAULT_SIZES,
        bearings: Sequence[float] = DEFAULT_BEARINGS, shapes: Sequence[str] = ("circle", "box"), seeds: int = 2,
        jpeg_quality: int = 85, max_range: float = 6.5, use_viewpoint: bool = True,
        subpixel: bool = True) -> list[CaseResult]:
    """All cases; the camera is the default mount with the image `width` x 3/4 width."""
    model = CameraModel(CameraModelParams(width=width, height=width * 3 // 4))
    renderer = CameraRenderer(model.params, RenderParams(), seed=11)
    params = CameraPerceptionParams(max_range=max_range, subpixel=subpixel)
    results = []
    seed = 0
    for shape in shapes:
        for size in sizes:
            for rng_m in ranges:
                for bearing in bearings:
                    for _ in range(seeds):
                        seed += 1
                        case = Case(shape, float(size), float(rng_m), float(bearing), seed)
                        results.append(run_case(case, model, renderer, params, jpeg_quality=jpeg_quality,
                                                use_viewpoint=use_viewpoint))
    return results


def summarise(results: Sequence[CaseResult]) -> list[dict[str, Any]]:
    """Rows per (shape, range): cases, detected share, centre error mean / p95 / max [m],
    radius error mean (signed) and mean |.| [m], perception time median [ms]."""
    rows = []
    keys = sorted({(r.case.shape, r.case.range) for r in results})
    for shape, rng_m in keys:
        sel = [r for r in results if r.case.shape == shape and r.case.range == rng_m]
        det = [r for r in sel if r.detected]
        ce = np.array([r.centre_error for r in det])
        re = np.array([r.radius_error for r in det])
        rows.append({
            "shape": shape,
            "range_m": rng_m,
            "cases": len(sel),
            "detected": len(det) / len(sel),
            "centre_err_mean_m": float(ce.mean()) if len(ce) else math.nan,
            "centre_err_p95_m": float(np.percentile(ce, 95)) if len(ce) else math.nan,
            "centre_err_max_m": float(ce.max()) if len(ce) else math.nan,
            "radius_err_mean_m": float(re.mean()) if len(re) else math.nan,
            "radius_err_abs_mean_m": float(np.abs(re).mean()) if len(re) else math.nan,
            "perception_ms_median": float(np.median([r.perception_ms for r in sel])),
        })
    return rows


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary as a Markdown table."""
    head = ("| shape | range [m] | cases | detected | centre err mean [m] | p95 [m] | max [m] | "
            "radius err mean [m] | mean abs [m] | perception [ms] |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['shape']} | {r['range_m']:.1f} | {r['cases']} | {100 * r['detected']:.0f} % | "
            f"{r['centre_err_mean_m']:.3f} | {r['centre_err_p95_m']:.3f} | {r['centre_err_max_m']:.3f} | "
            f"{r['radius_err_mean_m']:+.3f} | {r['radius_err_abs_mean_m']:.3f} | {r['perception_ms_median']:.1f} |"
        )
    return "\n".join(lines)


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--width", type=int, default=320, help="image width [px] (height = 3/4 width)")
    p.add_argument("--seeds", type=int, default=2, help="repetitions per (shape, size, range, bearing)")
    p.add_argument("--ranges", type=_floats, default=DEFAULT_RANGES, help="comma-separated centre ranges [m]")
    p.add_argument("--sizes", type=_floats, default=DEFAULT_SIZES, help="comma-separated radii / half sides [m]")
    p.add_argument("--bearings", type=_floats, default=DEFAULT_BEARINGS, help="comma-separated bearings [rad]")
    p.add_argument("--max-range", type=float, default=6.5, help="perception max_range for the run [m]")
    p.add_argument("--jpeg-quality", type=int, default=85, help="JPEG round trip quality (100 = none)")
    p.add_argument("--shape", action="append", choices=("circle", "box"), help="repeatable; default both")
    p.add_argument("--no-viewpoint", action="store_true", help="enclosing circles only (no arc fit)")
    p.add_argument("--no-subpixel", action="store_true", help="whole-pixel floor contacts")
    p.add_argument("--json", "--out", dest="out", metavar="FILE",
                   help="write the per-case records and the summary as JSON here (default: none; --out: old name)")


def _execute(args: argparse.Namespace) -> int:
    results = run(width=args.width, seeds=args.seeds, jpeg_quality=args.jpeg_quality, ranges=args.ranges,
                  sizes=args.sizes, bearings=args.bearings, max_range=args.max_range,
                  shapes=tuple(args.shape or ("circle", "box")), use_viewpoint=not args.no_viewpoint,
                  subpixel=not args.no_subpixel)
    rows = summarise(results)
    print(f"camera {args.width}x{args.width * 3 // 4}, JPEG quality {args.jpeg_quality}, "
          f"viewpoint arc fit {'off' if args.no_viewpoint else 'on'}, sub-pixel {'off' if args.no_subpixel else 'on'}")
    print(markdown(rows))
    within4 = [r for r in results if r.detected and r.case.range <= 4.0 and r.case.shape == "circle"]
    if within4:
        ce = np.array([r.centre_error for r in within4])
        print(f"\ncylinders within 4 m: centre error mean {ce.mean():.3f} m, p95 {np.percentile(ce, 95):.3f} m, "
              f"max {ce.max():.3f} m, share <= 0.1 m: {100 * np.mean(ce <= 0.1):.1f} %")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"summary": rows, "cases": [asdict(r) for r in results]}, f, indent=1)
    return 0


def register(subparsers: Any) -> None:
    """robotd-bench subcommand `perception` (for robotd.bench.cli's registry)."""
    p = subparsers.add_parser("perception", help="camera perception accuracy by range")
    _add_arguments(p)
    p.set_defaults(func=_execute)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m robotd.bench.perception_accuracy",
                                     description=__doc__.splitlines()[0])
    _add_arguments(parser)
    return _execute(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
