"""The in-process swarm engine: the BS, N agent cores and N fw_sim planes under one clock."""

from gcs.engine.swarm import EngineResult, SwarmEngine, run_seed

__all__ = ["EngineResult", "SwarmEngine", "run_seed"]
