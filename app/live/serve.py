"""``lsdp serve``'s live options: ``--listen``, ``--zmq``, ``--watch`` (hooks for app.ui.server).

:func:`add_options` adds them to the serve parser; :func:`start` opens the
live sources and the folder watcher for a running dashboard and returns a
:class:`LiveServices` to close on shutdown.
"""

from __future__ import annotations

import argparse
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.live.hub import LiveHub
from app.live.sources import LiveSourceError, parse_hostport
from app.live.watch import FolderWatcher

if TYPE_CHECKING:
    from app.store.store import Store

__all__ = ["DEFAULT_LISTEN", "add_options", "start", "LiveServices", "LiveSourceError"]

log = logging.getLogger(__name__)

#: where ``lsdp serve`` listens for UDP joint states unless told otherwise
DEFAULT_LISTEN = "127.0.0.1:9870"


def add_options(p: argparse.ArgumentParser) -> None:
    """Add ``--listen``, ``--zmq`` and ``--watch`` to the serve parser."""
    p.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                   help=f"UDP address for live joint states (JSON packets; default {DEFAULT_LISTEN}; "
                        "'none' switches it off)")
    p.add_argument("--zmq", default=None, metavar="tcp://HOST:PORT",
                   help="also subscribe to a ZeroMQ publisher of the same JSON packets")
    p.add_argument("--watch", type=Path, default=None, metavar="DIR",
                   help="import every new recording that appears in DIR (once it stops growing)")


@dataclass
class LiveServices:
    """What :func:`start` opened."""

    hub: LiveHub
    watcher: FolderWatcher | None

    def close(self) -> None:
        """Stop the watcher and the sources; a recording in progress is stored."""
        if self.watcher is not None:
            self.watcher.stop()
        self.hub.close()


def start(args: argparse.Namespace, store: Store, joint_names: tuple[str, ...], *,
          notify: Any = None) -> LiveServices:
    """Open the live sources and the watcher from the parsed options.

    Parameters
    ----------
    args : argparse.Namespace
        With ``listen``, ``zmq`` and ``watch`` (see :func:`add_options`).
    store : Store
    joint_names : tuple of str
        The robot's joints (packets and watched bags are matched to them).
    notify : callable, optional
        ``notify(title, body, color)`` for the dashboard's notifications.

    Raises
    ------
    LiveSourceError
        A malformed ``--listen`` address, a missing ``--watch`` folder; the
        message names the option. A source that cannot open (a port taken
        by another server) does not raise: the dashboard serves on, its Live
        tab and stderr say why and how to choose another.
    """
    listen_text = str(getattr(args, "listen", DEFAULT_LISTEN) or "none")
    listen = None if listen_text.lower() == "none" else parse_hostport(listen_text)
    hub = LiveHub(store, joint_names, listen=listen, zmq=getattr(args, "zmq", None))
    hub.start()
    watcher = None
    folder = getattr(args, "watch", None)
    if folder is not None:
        def on_import(path: Path, rec_id: int | None, error: str | None) -> None:
            if notify is None:
                return
            if error is None:
                notify("Imported", f"{path.name} (from --watch {folder})", "green")
            else:
                notify("Not imported", error, "red")

        try:
            watcher = FolderWatcher(folder, store, robot_joints=tuple(joint_names), on_import=on_import).start()
        except ValueError as exc:
            hub.close()
            raise LiveSourceError(str(exc)) from None
    for addr in hub.addresses:
        log.info("live: listening on %s", addr)
    for message in hub.unavailable:  # the dashboard goes on without that source; the Live tab says so
        print(f"warning: {message}", file=sys.stderr, flush=True)
    return LiveServices(hub, watcher)
