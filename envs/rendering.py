"""Figure 5-style pictures of the radiation-search environment (matplotlib).

Four panels, as in the paper's Figure 5: (a) global positions on the city map, (b) the
sensing table with the current beam sectors, (c) trajectories so far, (d) the
trilateration circles and the estimate when localized. The figure and its artists are
built once and updated in place (``set_data``, ``set_offsets``), so a frame costs one
canvas draw; images are shown at most ``max_pixels`` cells wide over the view window
(the patrol zone and key areas grown by ``d_max``), which keeps a 100-step recording to
a few seconds.
"""

from __future__ import annotations

import math

import matplotlib
import numpy as np

from envs.contract import scan_angles

SENSING_COLOURS = ((1.0, 1.0, 1.0), (1.0, 0.75, 0.35), (0.85, 0.1, 0.1))  # ST = 0, 1, 5


def view_window(config) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1): patrol zone ∪ key areas, grown by d_max, clipped to the map."""
    boxes = np.array([config.patrol_zone, *config.key_areas], dtype=np.float64)
    margin = config.d_max
    x0 = max(int(boxes[:, 0].min() - margin), 0)
    y0 = max(int(boxes[:, 1].min() - margin), 0)
    x1 = min(int(math.ceil(boxes[:, 2].max() + margin)), config.map_width)
    y1 = min(int(math.ceil(boxes[:, 3].max() + margin)), config.map_height)
    return x0, y0, x1, y1


class Renderer:
    """Draws one environment; ``draw()`` returns an (H, W, 3) uint8 frame."""

    def __init__(self, env, interactive: bool = False, max_pixels: int = 320, dpi: int = 64):
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        self.env = env
        cfg = env.config
        self.interactive = interactive
        if interactive:
            import matplotlib.pyplot as plt

            self._plt = plt
            plt.ion()
            self.figure = plt.figure(figsize=(10, 10), dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            self.figure = Figure(figsize=(10, 10), dpi=dpi)
            FigureCanvasAgg(self.figure)
        x0, y0, x1, y1 = self.window = view_window(cfg)
        self.stride = max(1, math.ceil(max(x1 - x0, y1 - y0) / max_pixels))
        extent = (x0, x1, y0, y1)
        obstacles = env.obstacles[y0:y1:self.stride, x0:x1:self.stride]
        grey = np.where(obstacles[..., None], 0.55, 1.0) * np.ones(3)
        axes = self.figure.subplots(2, 2)
        self.axes = axes.ravel()
        titles = ("(a) global positions", "(b) sensing table and beams", "(c) trajectories",
                  "(d) trilateration")
        self._sensing_cmap = matplotlib.colors.ListedColormap(SENSING_COLOURS)
        for ax, title in zip(self.axes, titles):
            ax.set_title(title, fontsize=11)
            ax.set_xlim(x0, x1)
            ax.set_ylim(y0, y1)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=7)
            if ax is not self.axes[1]:
                ax.imshow(grey, extent=extent, origin="lower", interpolation="nearest")
            for area in cfg.key_areas:
                ax.add_patch(Rectangle((area[0], area[1]), area[2] - area[0], area[3] - area[1], fill=False,
                                       edgecolor="tab:green", linestyle="--", linewidth=1.2))
        patrol = cfg.patrol_zone
        self.axes[0].add_patch(Rectangle((patrol[0], patrol[1]), patrol[2] - patrol[0], patrol[3] - patrol[1],
                                         fill=False, edgecolor="tab:purple", linestyle=":", linewidth=1.0))
        self._sensing_image = self.axes[1].imshow(
            np.zeros_like(obstacles, dtype=np.uint8), extent=extent, origin="lower", interpolation="nearest",
            cmap=self._sensing_cmap, vmin=0, vmax=2)
        m = cfg.n_uavs
        self._uavs = [ax.scatter(np.zeros(m), np.zeros(m), marker="s", s=36, c="tab:red", zorder=5)
                      for ax in self.axes]
        self._source = [ax.scatter([0], [0], marker="s", s=46, c="tab:blue", zorder=6) for ax in self.axes]
        colours = matplotlib.colormaps["tab10"]
        self._paths = [self.axes[2].plot([], [], "-", linewidth=1.2, color=colours(i % 10))[0] for i in range(m)]
        self._beams: list = []
        self._circles: list = []
        self._overlay: list = []
        self._estimate = self.axes[3].scatter([], [], marker="x", s=80, c="k", zorder=7)
        self._status = self.figure.suptitle("")
        # Drawn over the sensing image each frame: panel (b)'s key areas and frame.
        self._overlay = [p for p in self.axes[1].patches] + list(self.axes[1].spines.values())
        for artist in self._dynamic_artists():
            artist.set_animated(True)
        self._background = None

    def draw(self) -> np.ndarray | None:
        from matplotlib.patches import Circle, Wedge

        env = self.env
        cfg = env.config
        x0, y0, x1, y1 = self.window
        positions = env.uav_positions
        source = np.array(env.source_positions)  # every emitter (docs/model.md §11)
        for artist in self._uavs:
            artist.set_offsets(positions)
        for artist in self._source:
            artist.set_offsets(source)
        # (b) ST as colour indices 0/1/2 for values 0/1/5.
        sensing = env.sensing_table[y0:y1:self.stride, x0:x1:self.stride]
        self._sensing_image.set_data(np.where(sensing == 5, 2, sensing))
        for patch in self._beams + self._circles:
            patch.remove()
        self._beams, self._circles = [], []
        infos = env._infos()
        half = math.degrees(cfg.sector_half_angle)
        angles = scan_angles(cfg.n_sectors)
        for i, agent in enumerate(env.possible_agents):
            info = infos[agent]
            if info["scan"]:
                centre = math.degrees(angles[info["scan"] - 1])
                colour = SENSING_COLOURS[2] if info["detected"] else SENSING_COLOURS[1]
                wedge = Wedge(tuple(positions[i]), cfg.d_max, centre - half, centre + half, alpha=0.35,
                              facecolor=colour, edgecolor=colour, animated=True)
                self.axes[1].add_patch(wedge)
                self._beams.append(wedge)
            for distance in info["source_distances_est"]:  # a range circle per band it detects
                if distance is None:
                    continue
                circle = Circle(tuple(positions[i]), distance, fill=False, edgecolor="tab:red",
                                linewidth=1.0, animated=True)
                self.axes[3].add_patch(circle)
                self._circles.append(circle)
        for i, path in enumerate(self._paths):
            trajectory = np.asarray(env.trajectories[i])
            if len(trajectory):
                path.set_data(trajectory[:, 0], trajectory[:, 1])
        team = infos[env.possible_agents[0]]
        estimates = [estimate for estimate in team["source_estimates"] if estimate is not None]
        self._estimate.set_offsets(np.array(estimates) if estimates else np.empty((0, 2)))
        error = f", error {team['error']:.2f} m" if team["localized"] else ""
        emitters = (f" ({sum(team['localized_sources'])}/{cfg.n_sources} emitters)" if cfg.n_sources > 1 else "")
        self._status.set_text(f"t = {env.time_step}/{cfg.max_steps}   detecting {team['n_detecting']}/"
                              f"{cfg.n_uavs}   localized {team['localized']}{emitters}{error}")
        canvas = self.figure.canvas
        if self.interactive:
            for artist in self._dynamic_artists():
                artist.set_animated(False)
            canvas.draw_idle()
            self._plt.pause(1.0 / env.metadata["render_fps"])
            return None
        # Blitting: the static layers (axes, ticks, city, areas) are drawn once and restored
        # each frame; only the moving artists are drawn again (matplotlib's blitting recipe).
        if self._background is None:
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        canvas.restore_region(self._background)
        for artist in self._dynamic_artists():
            artist.axes.draw_artist(artist) if artist.axes is not None else self.figure.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def _dynamic_artists(self) -> list:
        return [self._sensing_image, *self._beams, *self._overlay, *self._paths, *self._circles, *self._uavs,
                *self._source, self._estimate, self._status]

    def close(self) -> None:
        if self.interactive:
            self._plt.close(self.figure)
        self.figure = None
