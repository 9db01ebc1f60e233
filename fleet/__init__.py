"""The distributed runtime: every AUV, the world, the channel and the
recorder as their own OS processes, joined by Eclipse Zenoh.

``bus`` (options, key expressions, the session), one module per node
(``world_node``, ``channel_node``, ``agent_node``, ``recorder_node``),
``nodes`` (a node by role) and ``launcher`` (a whole fleet, or one host's
part of it). Only this package imports zenoh.
"""
