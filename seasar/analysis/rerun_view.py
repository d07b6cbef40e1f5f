"""How a mission looks in Rerun: the entity paths derived from the name tree, the colours, the probability
image of a count map, and the blueprint (the layout of the views). :class:`seasar.analysis.rerun_sink.RerunSink`
draws with these; the table of what is drawn where is in its module.

What is drawn where:

=========================================  ==========================================================
``sar/uav/<id>/probmap``                   the UAV's map as an image, P (Eq. (14)) through viridis;
                                           cells never looked at in dark grey (``sar/usv/<id>/probmap``
                                           likewise, the USV's verification-sensor map)
``derived/fused_probmap``                  element-wise max of the latest UAV counts (Eq. (13))
``derived/coverage``                       fraction of fused-map cells with any look (columnar)
``sar/<kind>/<id>/telemetry/position``     the vehicle on the sea area (Points2D, columnar)
``sar/<kind>/<id>/telemetry/track``        its track so far (LineStrips2D, every ``track_period_s``)
``sar/<kind>/<id>/telemetry/battery_pct``  battery series (columnar), ``battery_wh`` likewise
``sar/usv/<id>/plan``                      the USV's planned route (LineStrips2D)
``sar/sim/truth/targets``                  ground-truth targets (Points2D)
``sar/usv/<id>/target``                    targets that USV confirmed (Points2D, cumulative)
``sar/sim/truth/detections``               a SAR case's survivors where first found (Points2D, cumulative)
``derived/sar/poc``                         a SAR case's POC of a survivor not yet found (the drift map of the
                                           fleet's looks, :meth:`~seasar.autonomy.driftmap.DriftMap.poc`), each
                                           frame over its own largest cell through magma, PNG-encoded, faint
                                           to clear where it is near 0 (every ``poc_period_s``)
``derived/sar/pos``                        a SAR case's expected POS (:mod:`seasar.analysis.sar`'s curve)
``derived/sar/found``                      the fraction of its survivors found (ground truth), at the same times
``derived/sar/survivor_tracks``            the survivors' true drift so far (LineStrips2D)
``derived/sar/corners``                    the area's corners labelled in latitude and longitude (static)
``sar/uav/<id>/charge_request``            an open request at the UAV (Points2D with its urgency)
``sar/usv/<id>/charge_assignment``         links UAV -> USV of its open assignments (LineStrips2D)
``sar/**/events``, ``sar/sim/events``      TextLog
=========================================  ==========================================================

The sea area is one 2D space in metres: ``x = east_m``, ``y = -north_m`` (the 2D view's y axis points
down, so north is up on screen; hovering shows minus the north coordinate). Images carry a
``Transform3D`` that places their cells there.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from seasar.autonomy.probmap import probability
from seasar.bridges.zenoh import codecs, keys

FUSED_MAP = "derived/fused_probmap"
COVERAGE = "derived/coverage"
REPORT = "derived/log_report"
TIMELINE = "sim_time"
UTC_TIMELINE = "utc"  # a SAR case on the earth's real times (its log's UTC epoch plus sim_time)
SAR = "derived/sar"  # a SAR case's layer: the POC, the POS curve, the survivors' drift, the area's corners
POC = f"{SAR}/poc"
POS = f"{SAR}/pos"
FOUND = f"{SAR}/found"
SURVIVOR_TRACKS = f"{SAR}/survivor_tracks"
CORNERS = f"{SAR}/corners"

UNSEEN_RGB = (45, 45, 45)
UAV_COLORS = [  # tab10
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
]
USV_COLOR = (250, 250, 250)
TRUTH_COLOR = (255, 40, 40)
CONFIRMED_COLOR = (255, 215, 0)
FOUND_COLOR = (0, 255, 64)
PLAN_COLOR = (255, 165, 0)
LINK_COLOR = (0, 255, 128)
REQUEST_COLOR = (255, 0, 255)
FAULT_COLOR = (255, 110, 0)  # where and when an injected fault struck
SURVIVOR_TRACK_COLOR = (0, 230, 255)  # a survivor's true drift (cyan, as the mission plot draws it)
POS_COLOR = (255, 200, 60)
CORNER_COLOR = (200, 200, 200)
LEVELS = {
    codecs.LogLevel.UNKNOWN: "INFO",
    codecs.LogLevel.DEBUG: "DEBUG",
    codecs.LogLevel.INFO: "INFO",
    codecs.LogLevel.WARNING: "WARN",
    codecs.LogLevel.ERROR: "ERROR",
    codecs.LogLevel.FATAL: "CRITICAL",
}


def viridis_lut() -> np.ndarray:
    """``[257, 3]`` uint8: matplotlib's viridis in rows 0-255 (the colour map of every probability image)
    and, in row 256, the dark grey of cells never looked at."""
    import matplotlib

    lut = (matplotlib.colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).round()
    return np.vstack([lut, [UNSEEN_RGB]]).astype(np.uint8)


def probability_rgb(
    n_pos: np.ndarray, n_neg: np.ndarray, detect_p: float, false_p: float, lut: np.ndarray
) -> np.ndarray:
    """Counts ``[H, W]`` -> ``[H, W, 3]`` uint8 image of P (Eq. (14)) through ``lut`` (:func:`viridis_lut`),
    north row first (flipped: row 0 of the grid is its south edge)."""
    idx = (probability(n_pos, n_neg, detect_p, false_p) * 255.0).astype(np.intp)  # P in [0, 1] -> 0..255
    idx[(n_pos + n_neg) == 0] = 256
    return np.take(lut, idx[::-1], axis=0)


def magma_lut() -> np.ndarray:
    """``[256, 3]`` uint8: matplotlib's magma (perceptually uniform, dark to bright), the POC's colour map
    (as in the mission plot)."""
    import matplotlib

    return (matplotlib.colormaps["magma"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).round().astype(np.uint8)


def poc_smooth_cells(n_cells: int, particles: int) -> float:
    """The Gaussian (its sigma, in cells) a replay smooths a POC frame with: 1.5 times the side of the
    square that holds one particle on average over the whole area, at least one cell (drift-piw's 20 000
    particles on 100 x 100 cells: 1.06; on 250 x 250 cells: 2.7). A display choice: below it the frame shows
    the particles' sampling noise as speckle."""
    return max(1.0, 1.5 * math.sqrt(n_cells * n_cells / max(particles, 1)))


def poc_levels(poc: np.ndarray, smooth_cells: float = 0.0) -> np.ndarray:
    """A POC grid ``[H, W]`` (row 0 the south edge) -> ``[H, W]`` uint8 levels, north row first: each cell's
    POC over the frame's largest (so the cloud reads at any spread), times 255, rounded; level 0 (below
    half a level) is drawn clear. An all-zero grid (the whole cloud outside the area) is all 0.
    ``smooth_cells`` > 0 first smooths the grid with a Gaussian of that many cells (scipy, edges reflected):
    a density of a few particles per cell reads as a cloud, not as speckle."""
    if smooth_cells > 0.0:
        from scipy.ndimage import gaussian_filter

        poc = gaussian_filter(poc.astype(np.float32), smooth_cells, mode="reflect")
    top = float(poc.max()) if poc.size else 0.0
    v = poc / top if top > 0.0 else np.zeros(poc.shape)
    return (np.clip(v[::-1], 0.0, 1.0) * 255.0).round().astype(np.uint8)


def poc_palette(lut: np.ndarray) -> np.ndarray:
    """``[256, 4]`` uint8, the colour of each POC level (:func:`poc_levels`): ``lut`` (:func:`magma_lut`),
    opaque as the square root of the level's fraction (the tail stays visible, the sea under it shows
    through), level 0 clear."""
    frac = np.arange(256) / 255.0
    alpha = np.where(frac > 0.0, 60.0 + 195.0 * np.sqrt(frac), 0.0)
    return np.column_stack([lut, alpha.round()]).astype(np.uint8)


def png_indexed(levels: np.ndarray, palette: np.ndarray) -> bytes:
    """``[H, W]`` uint8 levels and their ``[256, 4]`` RGBA palette as one palette PNG (Pillow, which
    matplotlib depends on): one byte a cell before compression, a few kB for a smooth frame of 100 x 100."""
    import io

    from PIL import Image

    img = Image.fromarray(levels, mode="L").convert("P")
    img.putpalette(palette.reshape(-1).tobytes(), rawmode="RGBA")
    buf = io.BytesIO()
    img.save(buf, format="PNG", compress_level=6)
    return buf.getvalue()


def area_corners(sc: Any) -> list[tuple[float, float, str]]:
    """A scenario's area corners as ``(north_m, east_m, label)``, SW, SE, NE, NW, each labelled in
    degrees and decimal minutes (:func:`seasar.sitl.geo.dm_text` of the run's frame)."""
    from seasar.sitl.geo import dm_text

    g = sc.area.grid
    s = g.size_m
    out = []
    for name, (n, e) in zip(("SW", "SE", "NE", "NW"), ((0.0, 0.0), (0.0, s), (s, s), (s, 0.0)), strict=True):
        lat, lon = sc.frame.geodetic(n, e)
        out.append((n, e, f"{name} {dm_text(float(lat), float(lon), 1)}"))
    return out


def sar_title(sc: Any) -> str:
    """The SAR sea view's name: the area's south-west and north-east corners in latitude and longitude."""
    c = area_corners(sc)
    return f"sea area, {c[0][2]} .. {c[2][2]}"


def uav_color(uav_id: int) -> tuple[int, int, int]:
    return UAV_COLORS[(uav_id - 1) % len(UAV_COLORS)]


def sea_xy(north_m: float, east_m: float) -> tuple[float, float]:
    """A NED position in the sea view's 2D coordinates (``x = east``, ``y = -north``)."""
    return (float(east_m), -float(north_m))


def make_blueprint(
    uav_ids: Iterable[int], usv_ids: Iterable[int], size_m: float = 10_000.0, sar_name: str | None = None
) -> Any:
    """The layout: the sea area (fused map, vehicles, tracks, routes, targets, links) on the left; the
    coverage curve, batteries and events on the right; every UAV's (and USV's) own map in tabs below.

    ``sar_name`` (a SAR case: :func:`sar_title`) names the sea view, which then also holds the case's layer
    (``derived/sar``: the POC over the fused map, the survivors' drift, the area's corners), and puts the
    POS curve with the fraction found at the top of the right column; None keeps the paper's layout."""
    import rerun.blueprint as rrb

    uavs, usvs = sorted(uav_ids), sorted(usv_ids)
    own_maps = [f"- /{keys.probmap('uav', u)}" for u in uavs] + [f"- /{keys.probmap('usv', s)}" for s in usvs]
    sar_layer = [f"+ /{SAR}/**", f"- /{POS}", f"- /{FOUND}"] if sar_name is not None else []
    sea = rrb.Spatial2DView(
        name=sar_name or "sea area",
        origin="/",
        contents=[
            f"+ /{FUSED_MAP}",
            *sar_layer,
            "+ /sar/**",
            "- /sar/**/battery_pct",
            "- /sar/**/battery_wh",
            "- /sar/**/events",
            *own_maps,
        ],
        visual_bounds=rrb.VisualBounds2D(x_range=[0.0, size_m], y_range=[-size_m, 0.0]),
    )
    map_views = [
        rrb.Spatial2DView(name=f"UAV {u} map", origin=f"/{keys.probmap('uav', u)}") for u in uavs
    ] + [rrb.Spatial2DView(name=f"USV {s} sensor map", origin=f"/{keys.probmap('usv', s)}") for s in usvs]
    top = rrb.Horizontal(sea, _panels(uavs, usvs, sar_name is not None), column_shares=[1.4, 1.0])
    body = rrb.Vertical(top, rrb.Tabs(*map_views), row_shares=[4, 1.2]) if map_views else top
    return rrb.Blueprint(body, collapse_panels=True)


def _panels(uavs: list[int], usvs: list[int], sar: bool) -> Any:
    """The right column: (a SAR case's POS curve,) coverage, UAV batteries, USV energy, events."""
    import rerun as rr
    import rerun.blueprint as rrb

    enc = rr.encodings
    whole = rrb.TimeAxis(
        view_range=enc.TimeRange(start=enc.TimeRangeBoundary.infinite(), end=enc.TimeRangeBoundary.infinite())
    )
    unit = rrb.ScalarAxis(range=(0.0, 1.0))
    panels = [
        rrb.TimeSeriesView(name="coverage", origin=f"/{COVERAGE}", axis_x=whole, axis_y=unit),
        rrb.TimeSeriesView(
            name="UAV battery [%]",
            origin="/sar/uav",
            contents=[f"+ /{keys.telemetry('uav', u)}/battery_pct" for u in uavs] or "$origin/**/battery_pct",
            axis_x=whole,
            axis_y=rrb.ScalarAxis(range=(0.0, 100.0)),
        ),
        rrb.TimeSeriesView(
            name="USV energy [Wh]",
            origin="/sar/usv",
            contents=[f"+ /{keys.telemetry('usv', s)}/battery_wh" for s in usvs] or "$origin/**/battery_wh",
            axis_x=whole,
        ),
        rrb.TextLogView(
            name="events",
            origin="/",
            contents=["+ /sar/sim/events", f"+ /{REPORT}"]
            + [f"+ /{keys.events('uav', u)}" for u in uavs]
            + [f"+ /{keys.events('usv', s)}" for s in usvs],
        ),
    ]
    shares = [1, 1.2, 1, 1.4]
    if sar:
        pos = rrb.TimeSeriesView(
            name="expected POS and survivors found",
            origin=f"/{SAR}",
            contents=[f"+ /{POS}", f"+ /{FOUND}"],
            axis_x=whole,
            axis_y=unit,
        )
        panels, shares = [pos, *panels], [1.3, 0.8, 1, 0.8, 1.2]
    return rrb.Vertical(*panels, row_shares=shares)


def is_drawn(key: str, sar: bool = False) -> bool:
    """Whether :class:`RerunSink` draws anything for ``key`` (live view can skip decoding the rest); with
    ``sar`` (a sink with a SAR layer) the looks and the clock are drawn too (the POC and the POS curve)."""
    try:
        s = keys.stream_of(key)
    except keys.KeyFormatError:
        return False
    if sar and s in (keys.Stream.LOOKS, keys.Stream.CLOCK):
        return True
    return s not in (
        keys.Stream.CAMERA,
        keys.Stream.SENSOR,
        keys.Stream.CLOCK,
        keys.Stream.SYNC,
        keys.Stream.LOOKS,
    )
