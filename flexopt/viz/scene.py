"""The 3D scene in matplotlib (paper Figs. 2, 3, 8-11), drawn in mm in the trocar frame: organs,
forbidden zones, trocar, the body as a tube at selected instants, the mixture's 1-sigma position
ellipsoids and the learned shape (GMR mean path, LQR curve, attractor points)."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from ..control.zone_log import ZoneSpan
from ..sim.geometry import Obstacle
from .canvas import MM, new_figure
from .meshes import covariance_axes, ellipsoid, tube, zone_mesh
from .run import RunData
from .shape import LearnedShape, learned_shape

SCENE_SIZE = (1000, 800)
ORGAN_COLOUR = "#d9776b"
ZONE_COLOUR = "#e6a700"   # forbidden zones: amber, hatched apart from the organs
MIXTURE_COLOUR = "#4daf4a"
GMR_COLOUR = "#1f5fd1"   # paper Fig. 2: the GMR trajectory in blue
LQR_COLOUR = "#d62728"   # paper Fig. 2: the minimal-curvature LQR curve and attractors in red
TROCAR_COLOUR = "#333333"
#: how much of the rigid shaft outside the patient to draw, in body radii: enough to show the
#: carrier's direction without stretching the axes to the carrier's full travel
OUTSIDE_RADII = 3.0


def instant_colours(n: int) -> list:
    """One colour per drawn instant, early = dark, late = bright."""
    cmap = colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.1, 0.9, max(n, 1))][:n]


class SceneAxes:
    """A 3D axes that draws in mm and remembers the extent of what it drew, for equal aspect."""

    def __init__(self, fig: Figure, *args, title: str = ""):
        # draw in the order added (surfaces first, lines and points last): matplotlib's depth sort
        # of whole artists would hide the learned curves inside the translucent tubes
        self.ax = fig.add_subplot(*args, projection="3d", computed_zorder=False)
        self.ax.set_xlabel("x [mm]")
        self.ax.set_ylabel("y [mm]")
        self.ax.set_zlabel("z, into the patient [mm]")
        self.ax.view_init(elev=18, azim=-62)
        if title:
            self.ax.set_title(title)
        self._points: list[np.ndarray] = []
        self.handles: list = []

    def include(self, *xyz: np.ndarray) -> None:
        """Make equal_aspect() keep these coordinates (mm) in view."""
        self._points.append(np.stack([np.ravel(c) for c in xyz], axis=1))

    def organs(self, obstacles: Sequence[Obstacle]) -> None:
        for o in obstacles:
            x, y, z = ellipsoid(np.asarray(o.center) * MM, o.matrix * np.asarray(o.semi_axes) * MM)
            self.ax.plot_surface(x, y, z, color=ORGAN_COLOUR, alpha=0.35, linewidth=0, shade=True)
            self.include(x, y, z)
        if obstacles:
            self.handles.append(Patch(color=ORGAN_COLOUR, alpha=0.5, label="organs"))

    def zones(self, spans: Sequence[ZoneSpan]) -> list:
        """The forbidden zones given during the run, each a translucent surface (the artists,
        in the order of ``spans``, for an animation to show while each holds)."""
        drawn = []
        for i, span in enumerate(spans):
            x, y, z = (c * MM for c in zone_mesh(span.zone, n=18))
            drawn.append(self.ax.plot_surface(x, y, z, color=ZONE_COLOUR, alpha=0.3, linewidth=0.3,
                                              edgecolor=ZONE_COLOUR, shade=False, gid=f"forbidden zone {i}"))
            self.include(x, y, z)
        if spans:
            self.handles.append(Patch(facecolor=ZONE_COLOUR, alpha=0.5, label=zone_label(spans)))
        return drawn

    def trocar(self, radius: float) -> None:
        """The port: a ring of 1.5 body radii in the z = 0 plane at the origin."""
        phi = np.linspace(0, 2 * np.pi, 40)
        r = 1.5 * radius * MM
        self.ax.plot(r * np.cos(phi), r * np.sin(phi), 0 * phi, color=TROCAR_COLOUR, lw=2.5)
        self.handles.append(Line2D([], [], color=TROCAR_COLOUR, lw=2.5, label="trocar port"))

    def port_axis(self, depth: float, outside: float) -> None:
        """The trocar point (the origin) and the port's axis (z, into the patient) from ``outside``
        m outside the patient to ``depth`` m inside."""
        self.ax.plot([0.0, 0.0], [0.0, 0.0], [-outside * MM, depth * MM], color=TROCAR_COLOUR, lw=1, ls="-.")
        self.ax.scatter([0.0], [0.0], [0.0], color=TROCAR_COLOUR, marker="x", s=60, depthshade=False, zorder=6)
        self.handles.append(Line2D([], [], color=TROCAR_COLOUR, lw=1, ls="-.", marker="x",
                                   label="trocar point, port axis (z)"))

    def arrows(self, points: np.ndarray, directions: np.ndarray, length: float, colour, label: str) -> None:
        """Arrows of ``length`` m from ``points`` (N, 3) m along the unit ``directions`` (N, 3)."""
        p, d = points * MM, directions * (length * MM)
        self.ax.quiver(*p.T, *d.T, color=colour, lw=1.1, arrow_length_ratio=0.25)
        self.handles.append(Line2D([], [], color=colour, lw=1.2, marker=">", ms=5, label=label))
        self.include(*(p + d).T)

    def body(self, backbone: np.ndarray, s: np.ndarray, radius: float, colour, label: str | None = None,
             alpha: float = 0.4) -> None:
        """The tube around the backbone (S, 3) m, from OUTSIDE_RADII radii outside the port to the tip."""
        keep = s >= -OUTSIDE_RADII * radius
        pts = backbone[keep] * MM
        if len(pts) < 2:
            return
        x, y, z = tube(pts, radius * MM)
        self.ax.plot_surface(x, y, z, color=colour, alpha=alpha, linewidth=0, shade=True)
        self.include(x, y, z)
        if label:
            self.handles.append(Patch(color=colour, label=label))

    def mixture(self, means: np.ndarray, covariances: np.ndarray, label: str | None = None) -> None:
        """1-sigma ellipsoids of the position block [x, y, z] of each component (means (K, 4),
        covariances (K, 4, 4) over [L, x, y, z], m and m^2); the legend entry says how many lie
        outside the patient (z < 0) and why."""
        for mu, cov in zip(means, covariances):
            x, y, z = ellipsoid(mu[1:4] * MM, covariance_axes(cov[1:4, 1:4]) * MM, n=18)
            self.ax.plot_wireframe(x, y, z, color=MIXTURE_COLOUR, alpha=0.45, linewidth=0.6)
            self.include(x, y, z)
        if len(means):
            label = label or f"mixture, 1 sigma ({len(means)} components)"
            outside = int(np.sum(np.asarray(means)[:, 3] < 0))
            if outside:  # a reader asks why the learned free space reaches outside the patient
                label += (f";\n{outside} outside the patient (z < 0): the initial\nmodel, from the body "
                          "before it entered (Alg. 2)")
            self.handles.append(Line2D([], [], color=MIXTURE_COLOUR, lw=1, label=label))

    def shape(self, shape: LearnedShape) -> None:
        if not len(shape.curve):
            return
        g, c, a = shape.gmr_mean * MM, shape.curve * MM, shape.attractors * MM
        self.ax.plot(*g.T, color=GMR_COLOUR, lw=2)
        self.ax.plot(*c.T, color=LQR_COLOUR, lw=2.5)
        self.handles += [Line2D([], [], color=GMR_COLOUR, lw=2, label="GMR mean path"),
                         Line2D([], [], color=LQR_COLOUR, lw=2.5, label="LQR curve (minimal curvature)")]
        if len(a):
            self.ax.scatter(*a.T, color=LQR_COLOUR, s=36, edgecolor="k", depthshade=False, zorder=5)
            self.handles.append(Line2D([], [], color=LQR_COLOUR, marker="o", mec="k", ls="",
                                       label="attractor points"))
        self.include(*c.T)

    def path(self, points: np.ndarray, colour, label: str, **style) -> None:
        """A polyline (T, 3) m, e.g. the tip path."""
        p = points * MM
        self.ax.plot(*p.T, color=colour, **style)
        self.handles.append(Line2D([], [], color=colour, label=label, **style))
        self.include(*p.T)

    def extent(self) -> np.ndarray:
        """Every coordinate (N, 3) in mm kept by include()."""
        return np.vstack(self._points) if self._points else np.zeros((1, 3))

    def equal_aspect(self, extent: np.ndarray | None = None, margin: float = 0.05) -> None:
        """Limits around ``extent`` (N, 3) mm (default self.extent()), one scale on all three axes."""
        pts = self.extent() if extent is None else extent
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = margin * max(float(np.max(hi - lo)), 1.0)
        lo, hi = lo - pad, hi + pad
        self.ax.set_xlim(lo[0], hi[0])
        self.ax.set_ylim(lo[1], hi[1])
        self.ax.set_zlim(lo[2], hi[2])
        self.ax.set_box_aspect(tuple(hi - lo))
        # ticks by the side's share of the largest: short sides of a tall scene stay legible
        span = hi - lo
        for axis, share in zip((self.ax.xaxis, self.ax.yaxis, self.ax.zaxis), span / span.max()):
            axis.set_major_locator(MaxNLocator(nbins=max(2, int(round(7 * share))), steps=[1, 2, 2.5, 5, 10]))

    def legend(self) -> None:
        """The legend outside the axes, on the right of the figure (room kept by the layout)."""
        self.ax.figure.legend(handles=self.handles, loc="outside right upper", fontsize=8)


def zone_label(spans: Sequence[ZoneSpan]) -> str:
    """"forbidden zones (from t = 0.00 s, 2.00-3.00 s)": each zone's times in the legend."""
    times = [f"{s.from_time:.2f} s on" if s.until_time is None else f"{s.from_time:.2f}-{s.until_time:.2f} s"
             for s in spans]
    return f"forbidden zone{'s' if len(spans) > 1 else ''} ({', '.join(times)})"


def draw_bodies(sa: SceneAxes, run: RunData, steps: Sequence[int]) -> None:
    """The body at each of ``steps``, coloured by time, with "t = ... s" legend entries."""
    a = run.arrays
    radius = float(a["radius"])
    for i, (k, colour) in enumerate(zip(steps, instant_colours(len(steps)))):
        sa.body(a["backbone"][k], a["backbone_s"][k], radius, colour, label=f"body at t = {a['t'][k]:.2f} s",
                alpha=0.55 if i == len(steps) - 1 else 0.3)


def draw_arm(sa: SceneAxes, run: RunData, steps: Sequence[int]) -> None:
    """The carrier arm (if any) at each of ``steps`` as a skeleton: base, joint origins, flange and
    the shaft's end (Arm.skeleton, saved as ``arm_skeleton``), coloured as the bodies."""
    if "arm_skeleton" not in run.arrays:
        return
    for i, (k, colour) in enumerate(zip(steps, instant_colours(len(steps)))):
        p = run.arrays["arm_skeleton"][k] * MM
        sa.ax.plot(*p[:-1].T, color=colour, lw=1.2, marker="o", ms=2.5)  # the links
        sa.ax.plot(*p[-2:].T, color=colour, lw=2.5)  # the rigid shaft
        sa.include(*p.T)
    sa.handles.append(Line2D([], [], color="gray", lw=1.2, marker="o", ms=2.5,
                             label=f"arm {run.arrays['arm_model']} (joints), shaft"))


def scene_figure(run: RunData, shape: LearnedShape | None = None, instants: int = 5) -> Figure:
    """The run up to the learned shape's step (all of it, or up to the retraction) in one 3D view:
    organs, trocar, body at ``instants`` instants, tip path, the final mixture and the learned shape
    (default learned_shape(run))."""
    shape = learned_shape(run) if shape is None else shape
    a = run.arrays
    fig = new_figure(*SCENE_SIZE)
    t_shape = a["t"][shape.step]
    sa = SceneAxes(fig, 1, 1, 1, title=f"{run.title}: final mixture and learned shape at t = {t_shape:.2f} s")
    sa.organs(run.obstacles)
    sa.zones(run.zones)
    sa.trocar(float(a["radius"]))
    draw_bodies(sa, run, run.instants(instants, last=shape.step))
    draw_arm(sa, run, run.instants(instants, last=shape.step))
    sa.path(a["tip"][:shape.step + 1], "k", "tip path", lw=0.8, ls=":")
    sa.mixture(a["gmm_means"], a["gmm_covariances"])
    sa.shape(shape)
    sa.equal_aspect()
    sa.legend()
    return fig
