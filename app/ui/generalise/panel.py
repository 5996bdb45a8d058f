"""The Generalise tab: a policy over task conditions from a cLSDP run, queried live.

- **Fit**: the cLSDP run (its demonstrations: train cLSDP on a set in the
  Train tab, or on the selected demonstrations with **Train cLSDP on the
  selected demonstrations**, a job in the worker), the condition (start / end posture, the racket's position T s
  after the start, or values typed per demonstration as ``demo,c1,…`` rows),
  the estimator (auto / ridge / GP); **Fit policy** fits it on a private
  thread and says which estimator and why.
- **Query**: a posture condition gets one slider per joint (the
  demonstrations' range and 25 % beyond it); the racket condition a draggable
  target in 3D (viser transform controls); typed values a text field. Every
  change queries the policy in-process (a small linear-algebra step, no worker
  round trip) and shows the primitive as the ghost, with its predictive std
  (as numbers, and as faint racket paths of eight draws from the predictive
  distribution).
  The demonstrations' conditions are dots in the scene (postures: where their
  racket is).
- **Keep** stores the shown primitive as a finished run (its own row in the
  runs table, ``options.source = "policy"``); **Download policy** sends the
  policy file (for ``lsdp policy query``).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from app.ui.generalise.state import CONDITIONS, GeneraliseState, clsdp_runs, keep_primitive

__all__ = ["GeneralisePanel"]

_NONE = "—"
ESTIMATORS = ("auto", "ridge", "gp")


class GeneralisePanel:
    """The Generalise tab of one view (see the module docstring)."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self.state = GeneraliseState(view.store, view.robot)
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="lsdp-generalise")
        self._lock = threading.RLock()
        self._runs: dict[str, int] = {}
        self._sliders: list[Any] = []
        self._target: Any = None
        self._dots: Any = None
        self._spread: Any = None
        self._fan_wanted = 0
        self._closed = False
        self._wanted: int | None = None  # a run queued here: chosen once it is done
        self.kept: list[int] = []
        gui = view.gui
        gui.add_markdown("**Generalise**: interpolate θ between the demonstrations of a cLSDP run "
                         "over a task condition; move the marker to get a new primitive.")
        self.run = gui.add_dropdown("cLSDP run", (_NONE,), initial_value=_NONE,
                                    hint="A finished cLSDP run on ≥ 2 demonstrations (Train tab, or the button below)")
        self.train = gui.add_button("Train cLSDP on the selected demonstrations",
                                    hint="Queue a cLSDP fit (the estimator's defaults) on the demonstrations "
                                         "selected in the Recordings tab; it appears above when done")
        self.condition = gui.add_dropdown("Condition", tuple(CONDITIONS), initial_value="Start posture")
        self.time_s = gui.add_number("T (s after the start)", 0.5, min=0.0, max=100.0, step=0.05,
                                     hint="Racket position condition: when")
        self.values = gui.add_text("Values per demonstration", "",
                                   hint="Typed values: rows 'demo,c1,c2' (demo = 1-based index or name), "
                                        "separated by ';' or new lines")
        self.estimator = gui.add_dropdown("Estimator", ESTIMATORS, initial_value="auto",
                                          hint="auto: by leave-one-demonstration-out error")
        self.fit_button = gui.add_button("Fit policy")
        self.summary = gui.add_markdown("No policy yet.")
        self.query_folder = gui.add_folder("Query", expand_by_default=True)
        with self.query_folder:
            self.typed = gui.add_text("Context", "", hint="The condition's values, comma-separated", visible=False)
            self.info = gui.add_markdown("")
        self.keep = gui.add_button("Keep primitive", disabled=True, hint="Store the shown primitive as a run")
        self.save = gui.add_button("Download policy", disabled=True,
                                   hint="The policy file (JSON) for lsdp policy query")
        guard = view.guard
        self.fit_button.on_click(guard(lambda e: self.fit_later(client=e.client), title="Policy not fitted"))
        self.train.on_click(guard(lambda e: self.train_selected(client=e.client), title="Not queued"))
        self.keep.on_click(guard(lambda e: self.keep_shown(client=e.client), title="Not kept"))
        self.save.on_click(guard(lambda e: self.download_policy(client=e.client), title="Not downloaded"))
        self.typed.on_update(guard(lambda _e: self.ask_typed(), title="Not queried"))
        self.condition.on_update(lambda _e: self._show_condition_fields())
        self._show_condition_fields()
        self.refresh_runs()
        self._unsub = view.ctx.subscribe(self.refresh_runs)

    def _show_condition_fields(self) -> None:
        """T only for the racket position, the values field only for typed values."""
        spec = CONDITIONS.get(self.condition.value)
        self.time_s.visible = spec == "frame"
        self.values.visible = spec is None

    # ------------------------------------------------------------ runs
    def refresh_runs(self) -> None:
        """Re-read the cLSDP runs for the dropdown (keeps the choice when it is still there)."""
        if self._closed:
            return
        runs = clsdp_runs(self.view.store)
        labels = [label for _, label in runs] or [_NONE]
        with self._lock:
            self._runs = {label: rid for rid, label in runs}
            current = self.run.value
            wanted = next((label for rid, label in runs if rid == self._wanted), None)
            if wanted is not None:
                current, self._wanted = wanted, None
            self.run.options = tuple(labels)
            self.run.value = current if current in labels else labels[0]

    def train_selected(self, client: Any = None) -> int:
        """Queue a cLSDP run on the selected demonstrations (job worker); returns its id."""
        from app.core import CoupledLSDP

        if self.view.jobs is None:
            raise ValueError("this dashboard has no job worker")
        demo_ids = self.view.selected_demo_ids()
        if len(demo_ids) < 2:
            raise ValueError(f"select at least 2 demonstrations (Recordings tab), got {len(demo_ids)}")
        est = CoupledLSDP()
        run_id = int(self.view.jobs.train("clsdp", float(est.lambda1), float(est.lambda2), list(demo_ids), {}))
        self._wanted = run_id
        self.summary.content = f"cLSDP run #{run_id} on {len(demo_ids)} demonstrations queued; it is listed above when done."
        return run_id

    # ------------------------------------------------------------ fit
    def fit_later(self, client: Any = None) -> Any:
        """Fit on the private thread (the regression and its leave-one-out choice); returns the future."""
        run_id = self._runs.get(self.run.value)
        if run_id is None:
            raise ValueError("no cLSDP run to build on: train cLSDP on ≥ 2 demonstrations (Train tab) first")
        spec = CONDITIONS[self.condition.value]
        text = self.values.value.replace(";", "\n")
        self.summary.content = "Fitting the policy …"
        self.fit_button.disabled = True

        def work() -> None:
            try:
                self.view.run_guarded(lambda: self._fit(run_id, spec, text), client, title="Policy not fitted")
            finally:
                self.fit_button.disabled = False
                if self.state.policy is None or self.state.run_id != run_id:
                    self.summary.content = self.state.summary()

        return self._pool.submit(work)

    def _fit(self, run_id: int, spec: str | None, text: str) -> None:
        self.state.fit(run_id, spec, self.estimator.value, time_s=float(self.time_s.value), values_text=text)
        with self.view.gui_batch():
            self.summary.content = self.state.summary()
            self.save.disabled = False
            self._build_marker()
        self.ask(self.state.ranges()[2])

    def _clear_marker(self) -> None:
        for s in self._sliders:
            s.remove()
        self._sliders = []
        for h in (self._target, self._dots, self._spread):
            if h is not None:
                h.remove()
        self._target = self._dots = self._spread = None

    def _build_marker(self) -> None:
        """Sliders for a posture, a 3-D target for a racket position, a text field for typed values."""
        self._clear_marker()
        pol = self.state.policy
        lo, hi, mid = self.state.ranges()
        scene = self.view.target.scene
        dots = self.state.dots()
        if dots.shape[0]:
            self._dots = scene.add_point_cloud("/generalise/demonstrations", points=dots.astype(np.float32),
                                               colors=(255, 170, 0), point_size=0.03)
        self.typed.visible = pol.condition.kind == "values"
        if pol.condition.is_posture:
            with self.query_folder:
                for i, label in enumerate(pol.condition.labels):
                    s = self.view.gui.add_slider(label, float(lo[i]), float(hi[i]), float((hi[i] - lo[i]) / 200),
                                                 float(mid[i]), hint="rad; the demonstrations' range ± 25 %")
                    s.on_update(self.view.guard(lambda _e: self.ask(self.slider_context()), title="Not queried"))
                    self._sliders.append(s)
        elif pol.condition.kind == "frame":
            self._target = scene.add_transform_controls("/generalise/target", scale=0.25, position=tuple(mid),
                                                        disable_rotations=True)
            self._target.on_update(lambda _e: self.view.run_guarded(
                lambda: self.ask(np.asarray(self._target.position, dtype=float)), title="Not queried"))
        else:
            self.typed.value = ",".join(f"{v:.4g}" for v in mid)

    def slider_context(self) -> np.ndarray:
        return np.array([float(s.value) for s in self._sliders])

    def ask_typed(self) -> None:
        from app.policy.conditions import parse_context

        pol = self.state.policy
        if pol is None or pol.condition.kind != "values":
            return
        self.ask(parse_context(self.typed.value, pol.n_dims, pol.condition.labels))

    # ------------------------------------------------------------ query
    def ask(self, context: Any) -> Any:
        """Query the policy at ``context`` and show the primitive as the ghost; returns the query."""
        q = self.state.ask(context)
        self.view.show_primitive(q.primitive)
        self.info.content = self.state.describe_query()
        self.keep.disabled = False
        with self._lock:  # the fan after the ghost, off the release -> ghost path; only the newest is drawn
            self._fan_wanted += 1
            ticket = self._fan_wanted
        self._pool.submit(self._show_spread, ticket)
        return q

    def _show_spread(self, ticket: int | None = None) -> None:
        """The uncertainty in the scene: faint racket paths of draws from the predictive distribution."""
        if self._closed or (ticket is not None and ticket != self._fan_wanted):
            return  # a newer query asked for its own fan meanwhile
        paths = self.state.spread()
        if not paths.shape[0]:
            return
        segs = np.concatenate([np.stack([p[:-1], p[1:]], axis=1) for p in paths]).astype(np.float32)
        if self._spread is None:
            self._spread = self.view.target.scene.add_line_segments(
                "/generalise/spread", segs, (120, 160, 255), thickness=0.002)
        else:
            self._spread.points = segs

    def download_policy(self, client: Any = None) -> str:
        """Send the policy file to the browser; returns its name."""
        from app.policy import policy_to_json

        st = self.state
        if st.policy is None or st.run_id is None:
            raise ValueError("fit a policy first")
        name = f"policy_run{st.run_id}_{st.policy.condition.kind}.json"
        self.view.download(name, (policy_to_json(st.policy, indent=1) + "\n").encode())
        return name

    def keep_shown(self, client: Any = None) -> int:
        """Store the shown primitive as a finished run; returns its id."""
        q, st = self.state.query, self.state
        if q is None or st.run_id is None:
            raise ValueError("nothing to keep: fit a policy and move the marker first")
        run_id = keep_primitive(self.view.store, q.primitive, base_run=st.run_id, demo_ids=st.demo_ids,
                                context=q.context.tolist(), spec=st.policy.condition.spec)
        self.kept.append(run_id)
        self.view.notify("Kept", f"The policy's primitive is run #{run_id}.", client=client)
        return run_id

    def close(self) -> None:
        self._closed = True
        self._unsub()
        self._pool.shutdown(wait=False, cancel_futures=True)
