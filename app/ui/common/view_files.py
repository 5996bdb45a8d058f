"""Files a tab sends (a mixin of :class:`~app.ui.common.view.ClientView`): downloads and figures.

:meth:`Downloads.download` sends bytes to this tab (or another client) and keeps
the last ones in the view's ``downloads`` (tests, logs); figures
(:class:`app.export.figures.Plot`) go as CSV, SVG or PNG; the joint plots as shown
are one of them. It reads the view's ``plots``, ``plots_download``, ``robot``,
``_clip``, ``lock``, ``client`` and ``closed``.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Downloads"]


class Downloads:
    """The downloads of a :class:`~app.ui.common.view.ClientView` (see the module docstring)."""

    def download(self, name: str, data: bytes, *, client: Any = None) -> None:
        """Send a file to ``client`` (default: this tab) to download."""
        self.downloads.append((name, bytes(data)))
        target = client if client is not None else self.client
        if target is not None and not (target is self.client and self.closed):
            target.send_file_download(name, bytes(data), save_immediately=True)

    def joint_figure(self) -> Any:
        """The joint plots as shown, as an :class:`app.export.figures.Plot`."""
        from app.export.figures import joint_plot
        from app.ui.common.plots import DEMO_STROKE, GHOST_STROKES
        from app.ui.common.widgets import _hex

        c = self.plots.curves()
        colors = [DEMO_STROKE, *GHOST_STROKES]
        series = [(label, arr.T, _hex(colors[k]) if k < len(colors) else None)
                  for k, (label, arr) in enumerate(c["series"].items())]
        with self.lock:
            label = self._clip.label
        return joint_plot(c["t"], self.robot.joint_names, series, derivative=c["quantity"], title=label or None)

    def _on_plots_download(self, event: Any) -> None:
        from app.ui.common.widgets import FORMATS, _clicked

        self.download_joint_plots(FORMATS[_clicked(event, self.plots_download)], client=event.client)

    def download_figure(self, stem: str, fig: Any, fmt: str, *, client: Any = None) -> None:
        """Send ``fig`` (an :class:`app.export.figures.Plot`) as ``<stem>.<fmt>``,
        ``fmt`` "csv" (its numbers), "svg" or "png"."""
        from app.export import figures

        data = figures.to_csv(fig).encode() if fmt == "csv" else figures.to_image(fig, fmt)
        self.download(f"{stem}.{fmt}", data, client=client)

    def download_joint_plots(self, fmt: str, client: Any = None) -> None:
        """Send the joint plots as ``fmt`` ("csv", "svg", "png")."""
        self.download_figure("joint-plots", self.joint_figure(), fmt, client=client)
