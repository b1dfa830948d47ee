"""The interactive 3D view of a run: ONE self-contained HTML file (plotly, with plotly.js inlined,
so it opens offline) with a time slider over the saved instants, organs, the body tube and
backbone (and a carrier arm as a skeleton of its joints, flange and shaft), the forbidden zones
(each named by the times it held), the final mixture's
1-sigma ellipsoids and the learned shape. Lengths in mm."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .canvas import MM
from .meshes import covariance_axes, ellipsoid, tube, zone_mesh
from .run import RunData
from .scene import (GMR_COLOUR, LQR_COLOUR, MIXTURE_COLOUR, ORGAN_COLOUR, OUTSIDE_RADII, TROCAR_COLOUR, ZONE_COLOUR,
                    zone_label)
from .shape import LearnedShape, learned_shape

#: slider positions at most: every saved step would make a file of tens of MB
MAX_FRAMES = 120
BODY_COLOUR = "#6a51a3"
ARM_COLOUR = "#555555"
#: the camera looks from the matplotlib figures' side (elevation 18 deg, azimuth -62 deg) at
#: plotly's default distance (|(1.25, 1.25, 1.25)|), times the scene box's longest side
CAMERA_DIRECTION = np.array([np.cos(np.radians(18)) * np.cos(np.radians(-62)),
                             np.cos(np.radians(18)) * np.sin(np.radians(-62)), np.sin(np.radians(18))])
CAMERA_DISTANCE = 1.25 * np.sqrt(3)
#: the share of the longest side the distance grows by (seen from the side, a tall box shows its
#: height but not its diagonal; measured on the shipped scenes in headless Chromium)
CAMERA_FIT = 0.8


def _flat(colour: str) -> list:
    return [[0, colour], [1, colour]]


def _surface(x, y, z, colour: str, opacity: float, name: str, legend: bool, group: str | None = None):
    import plotly.graph_objects as go

    return go.Surface(x=x, y=y, z=z, colorscale=_flat(colour), showscale=False, opacity=opacity, name=name,
                      showlegend=legend, legendgroup=group or name, hoverinfo="name")


def _body(run: RunData, k: int) -> tuple:
    """The tube surface and the backbone line of step k, in mm."""
    import plotly.graph_objects as go

    a = run.arrays
    radius = float(a["radius"])
    pts = a["backbone"][k][a["backbone_s"][k] >= -OUTSIDE_RADII * radius] * MM
    if len(pts) < 2:  # nothing near the port yet: a zero-size tube keeps the trace's type
        pts = np.repeat(a["backbone"][k][-1:] * MM, 2, axis=0)
    x, y, z = tube(pts, radius * MM, n=16)
    out = (_surface(x, y, z, BODY_COLOUR, 0.55, "body", True),
           go.Scatter3d(x=pts[:, 0], y=pts[:, 1], z=pts[:, 2], mode="lines", line=dict(color="black", width=4),
                        name="backbone"))
    if "arm_skeleton" in a:  # the carrier arm: joint origins, flange and shaft as a skeleton
        arm = a["arm_skeleton"][k] * MM
        out += (go.Scatter3d(x=arm[:, 0], y=arm[:, 1], z=arm[:, 2], mode="lines+markers",
                             line=dict(color=ARM_COLOUR, width=6), marker=dict(size=3, color=ARM_COLOUR),
                             name=f"arm {a['arm_model']}"),)
    return out


def view_figure(run: RunData, shape: LearnedShape | None = None):
    """The plotly Figure of the view (see the module docstring)."""
    import plotly.graph_objects as go

    shape = learned_shape(run) if shape is None else shape
    a = run.arrays
    radius = float(a["radius"])
    static = []
    for i, o in enumerate(run.obstacles):
        x, y, z = ellipsoid(np.asarray(o.center) * MM, o.matrix * np.asarray(o.semi_axes) * MM, n=32)
        static.append(_surface(x, y, z, ORGAN_COLOUR, 0.45, "organs", i == 0))
    for i, span in enumerate(run.zones):  # each named by when it held
        x, y, z = (c * MM for c in zone_mesh(span.zone, n=32))
        static.append(_surface(x, y, z, ZONE_COLOUR, 0.35, f"{zone_label([span])}", True, f"zone {i}"))
    for i, (mu, cov) in enumerate(zip(a["gmm_means"], a["gmm_covariances"])):
        x, y, z = ellipsoid(mu[1:4] * MM, covariance_axes(cov[1:4, 1:4]) * MM, n=24)
        static.append(_surface(x, y, z, MIXTURE_COLOUR, 0.18, "mixture, 1 sigma", i == 0))
    phi = np.linspace(0, 2 * np.pi, 48)
    r = 1.5 * radius * MM
    static.append(go.Scatter3d(x=r * np.cos(phi), y=r * np.sin(phi), z=0 * phi, mode="lines",
                               line=dict(color=TROCAR_COLOUR, width=6), name="trocar port"))
    tip = a["tip"] * MM
    static.append(go.Scatter3d(x=tip[:, 0], y=tip[:, 1], z=tip[:, 2], mode="lines",
                               line=dict(color="gray", width=2, dash="dot"), name="tip path"))
    for pts, colour, name in ((shape.gmr_mean, GMR_COLOUR, "GMR mean path"),
                              (shape.curve, LQR_COLOUR, "LQR curve")):
        if len(pts):
            p = pts * MM
            static.append(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines",
                                       line=dict(color=colour, width=6), name=name))
    if len(shape.attractors):
        p = shape.attractors * MM
        static.append(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="markers",
                                   marker=dict(color=LQR_COLOUR, size=5, line=dict(color="black", width=1)),
                                   name="attractor points"))
    steps = np.unique(np.linspace(0, len(a["t"]) - 1, min(MAX_FRAMES, len(a["t"]))).round().astype(int))
    # the traces that each frame replaces: the body tube and backbone, and the arm's skeleton
    moving = list(range(len(static), len(static) + (3 if "arm_skeleton" in a else 2)))
    frames = [go.Frame(data=list(_body(run, k)), traces=moving, name=str(k)) for k in steps]
    fig = go.Figure(data=static + list(_body(run, int(steps[-1]))), frames=frames)
    # fixed, equal-scale axes around the organs and every frame's body: no rescaling while sliding
    every = np.vstack([np.column_stack([np.ravel(c) for c in (t.x, t.y, t.z)]) for t in fig.data + tuple(
        d for f in frames for d in f.data) if t.x is not None])
    lo, hi = every.min(axis=0), every.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    # aspectmode "data" scales the box by span / geometric mean of the spans; the camera backs
    # off by the longest side so that a tall scene fits the view instead of being cropped
    span = hi - lo
    longest = float(np.max(span / np.prod(span) ** (1 / 3)))
    eye = CAMERA_DIRECTION * CAMERA_DISTANCE * max(1.0, CAMERA_FIT * longest)
    # 120 time labels under the slider overlap: hidden (transparent); the current time shows above it
    slider = dict(active=len(steps) - 1, pad=dict(t=30), x=0.12, len=0.88,
                  currentvalue=dict(prefix="t = ", suffix=" s", xanchor="right", font=dict(size=14, color="black")),
                  font=dict(color="rgba(0,0,0,0)"), minorticklen=0,
                  steps=[dict(method="animate", label=f"{a['t'][k]:.2f}",
                              args=[[str(k)], dict(mode="immediate", frame=dict(duration=0, redraw=True),
                                                   transition=dict(duration=0))]) for k in steps])
    play = dict(type="buttons", direction="right", showactive=False, x=0.0, y=0.0, xanchor="left", yanchor="top",
                pad=dict(t=30),
                buttons=[dict(label="play", method="animate",
                              args=[None, dict(frame=dict(duration=60, redraw=True), fromcurrent=True)]),
                         dict(label="pause", method="animate",
                              args=[[None], dict(mode="immediate", frame=dict(duration=0, redraw=False))])])
    ticks = [max(2, int(round(8 * share))) for share in span / span.max()]  # fewer on the short sides
    fig.update_layout(
        title=f"{run.title} (lengths in mm; drag the slider to move in time)",
        scene=dict(xaxis=dict(title="x [mm]", range=[lo[0], hi[0]], nticks=ticks[0]),
                   yaxis=dict(title="y [mm]", range=[lo[1], hi[1]], nticks=ticks[1]),
                   zaxis=dict(title="z, into the patient [mm]", range=[lo[2], hi[2]], nticks=ticks[2]),
                   aspectmode="data", camera=dict(eye=dict(x=eye[0], y=eye[1], z=eye[2]))),
        sliders=[slider], updatemenus=[play], margin=dict(l=0, r=0, t=40, b=0),
        legend=dict(x=0.0, y=1.0, bgcolor="rgba(255,255,255,0.8)"), paper_bgcolor="white")
    return fig


def write_view(run: RunData, path: Path, shape: LearnedShape | None = None) -> Path:
    """Write the view as one HTML file with plotly.js inlined (no network needed to open it)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    view_figure(run, shape).write_html(path, include_plotlyjs=True, full_html=True, auto_play=False,
                                       default_width="100%", default_height="100vh")
    return path
