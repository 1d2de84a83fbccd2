"""Rendering: the graph with followers coloured by ||e_i||, and the error traces over time.

``rgb_array`` draws off-screen with matplotlib's Agg canvas; ``human`` shows the same figure in a
pyplot window (on a machine without a display matplotlib falls back to a non-interactive backend).
"""

from __future__ import annotations

import numpy as np

from ftmas_env.scenario import Scenario

_MAX_TRACES = 16


class Renderer:
    """Keeps the error history of one env (batch index 0) and draws it."""

    def __init__(self, scenario: Scenario, render_mode: str):
        self.scenario = scenario
        self.render_mode = render_mode
        topo = scenario.topology
        N = topo.n_agents
        if topo.positions is not None:
            self.pos = topo.positions
        else:
            ang = 2 * np.pi * np.arange(N) / N
            self.pos = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        W = topo.adjacency.tocoo()
        self.directed = not topo.is_undirected
        keep = np.ones(W.nnz, dtype=bool) if self.directed else W.row < W.col
        self.edges = np.stack([W.col[keep], W.row[keep]], axis=1)  # [sender j, receiver i] of w_ij
        self.times: list[float] = []
        self.errors: list[np.ndarray] = []
        self.ratios: list[float] = []
        self._fig = None

    def __getstate__(self) -> dict:
        """A copy keeps the history but not the window: it opens its own on its first render."""
        return {**self.__dict__, "_fig": None}

    def reset(self) -> None:
        self.times.clear()
        self.errors.clear()
        self.ratios.clear()

    def record(self, t: float, error_norms: np.ndarray, ftb_ratio: float) -> None:
        """Append one time sample: t (s), ||e_i|| (N,), V / c2."""
        self.times.append(float(t))
        self.errors.append(np.asarray(error_norms, dtype=float).copy())
        self.ratios.append(float(ftb_ratio))

    def _draw(self, fig) -> None:
        from matplotlib import cm, colors

        fig.clear()
        ax_g, ax_e = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1.4]})
        err = self.errors[-1] if self.errors else np.zeros(len(self.pos))
        norm = colors.Normalize(vmin=0.0, vmax=max(float(err.max()), 1e-6))
        P = self.pos
        if len(self.edges) <= 20000:
            for j, i in self.edges:
                if self.directed:  # an arrow from the sender j to the receiver i
                    ax_g.annotate("", xy=P[i], xytext=P[j], zorder=1, arrowprops={
                        "arrowstyle": "-|>", "color": "0.6", "lw": 0.8, "shrinkA": 8, "shrinkB": 8})
                else:
                    ax_g.plot(P[[i, j], 0], P[[i, j], 1], color="0.75", lw=0.8, zorder=1)
        leader = np.array([P[:, 0].mean(), P[:, 1].max() + 0.3 * (np.ptp(P[:, 1]) + 1.0)])
        for i in np.flatnonzero(self.scenario.topology.pinning > 0):
            ax_g.plot([leader[0], P[i, 0]], [leader[1], P[i, 1]], color="tab:red", lw=0.8, ls="--", zorder=1)
        size = 200 if len(P) <= 50 else max(2.0, 4000 / len(P))
        ax_g.scatter(P[:, 0], P[:, 1], c=err, cmap="viridis", norm=norm, s=size, zorder=2, edgecolors="k")
        ax_g.scatter([leader[0]], [leader[1]], marker="*", s=300, color="tab:red", zorder=3)
        fig.colorbar(cm.ScalarMappable(norm=norm, cmap="viridis"), ax=ax_g, label="||e_i||")
        ax_g.set_title(f"{self.scenario.id}  t = {self.times[-1] if self.times else 0.0:.3f} s")
        ax_g.set_axis_off()
        if self.times:
            E = np.array(self.errors)
            for i in range(min(E.shape[1], _MAX_TRACES)):
                ax_e.plot(self.times, E[:, i], lw=1)
            ax_e.plot(self.times, self.ratios, color="k", ls="--", lw=1.2, label="V / c2")
            ax_e.legend(loc="upper right")
        ax_e.set_xlabel("t [s]")
        ax_e.set_ylabel("||x_i - x_0||")
        ax_e.grid(alpha=0.3)
        fig.tight_layout()

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            fig = Figure(figsize=(9, 4), dpi=80)
            canvas = FigureCanvasAgg(fig)
            self._draw(fig)
            canvas.draw()
            return np.asarray(canvas.buffer_rgba())[..., :3].copy()
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(figsize=(9, 4), dpi=80)
        self._draw(self._fig)
        self._fig.canvas.draw_idle()
        plt.pause(0.001)
        return None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
