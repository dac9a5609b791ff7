"""kbgrasp: knowledge-based, task-oriented grasp planning in MuJoCo.

The pipeline, one module (or subpackage) per stage:
models (``models/``) -> scene -> execution -> knowledge base -> codebook (``kbgrasp.som``)
-> selection -> replay.
"""

__version__ = "0.1.0"
