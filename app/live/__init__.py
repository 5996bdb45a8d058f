"""Live capture: joint states from the robot over UDP or ZeroMQ, validated, counted,
recorded into the store and cut into candidate demonstrations as they happen.

Modules: :mod:`~app.live.packets` (the packet format and its validation),
:mod:`~app.live.counters`, :mod:`~app.live.sources` (UDP / ZeroMQ threads),
:mod:`~app.live.online` (movement detection on the stream),
:mod:`~app.live.recorder` (samples into the store while recording),
:mod:`~app.live.strip` (the last seconds of joint speed, for the dashboard),
:mod:`~app.live.hub` (what the server runs: sources, live pose, recorder).
"""
