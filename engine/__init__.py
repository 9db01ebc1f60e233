"""The in-process runtime: the tick shared with the fleet, the engine, the record."""

from auvhunt.engine.inprocess import EngineRun, run_episode
from auvhunt.engine.record import Record, TickEntry

__all__ = ["EngineRun", "Record", "TickEntry", "run_episode"]
