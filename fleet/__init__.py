"""The distributed runtime: every AUV, the world, the channel and the
recorder as their own OS processes, joined by Eclipse Zenoh.

``bus`` (the session) with what it is made of: ``options`` (how a node
joins Zenoh), ``keys`` (key expressions, the signed 'ctl'), ``watch`` (is
the world still there), ``counters``, ``endpoints`` (addresses and hosts),
``names`` (a node's name), ``log``; ``intake`` (the per-tick buffer) and
``machine`` (a node's step); one module per node (``world_node``,
``channel_node``, ``agent_node``, ``recorder_node``, ``viewer_node``), each a
state machine and a short Zenoh loop; ``nodes`` (a node by role) and
``launcher`` (a whole fleet, or one host's part of it). Only this package
imports zenoh.
"""
