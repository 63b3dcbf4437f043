"""Policy serving (after OpenPI): the wire format, the server, its clients and what it serves.

:mod:`.protocol` is OpenPI's msgpack-numpy wire format; :mod:`.client` the websocket and
in-process clients; :mod:`.server` the websocket server; :mod:`.inference` a policy and its
processor behind one ``infer`` call; :mod:`.lerobot_stock` a stock LeRobot checkpoint the
same way; :mod:`.serving` what ``uam-serve`` serves (a bundle's policy or a bare checkpoint).

``protocol`` and ``client`` have openpi-client's light dependencies only (numpy, msgpack,
websockets): they must load neither torch, mujoco, lerobot, :mod:`pipeline.policy` nor
:mod:`pipeline.data` (a test checks), so this ``__init__`` imports nothing.
"""
