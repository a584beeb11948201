"""Files a run writes: checkpoints (bitwise resume) and fields / histories for ParaView and plots."""

from fem_grains.solver.io.checkpoint import read_checkpoint, write_checkpoint
from fem_grains.solver.io.fields import FieldWriter, gather_nodal, write_history, write_state

__all__ = ["FieldWriter", "gather_nodal", "read_checkpoint", "write_checkpoint", "write_history", "write_state"]
