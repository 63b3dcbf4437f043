"""Realization of asynchronous action chunks (paper, Sec. V): MPAR and its baselines.

:mod:`.path` turns a chunk into a whole-body path; :mod:`.mpar` projects the measured
state onto it, schedules the handoff and bridges to it (``Takeover``); :mod:`.realize` is
the progress-parameterised MINCO realization (+ :mod:`._tracking_jit`, its compiled
kernel); :mod:`.clearance` and :mod:`.envelope` the collision terms; :mod:`.trajectory`
the committed command trajectory; :mod:`.rtc_direct` the RTC baseline.

It builds on planning, expert (the whole-body groups), robot, scene and
:mod:`pipeline.config.runtime_schema` (its projection, bridge and realize records); it must
not import serving, bundle, episode (other than lazily for the expected latency), torch or
mujoco.
"""
