"""The robot brains (docs/design.md, "The brain, the medium, the plant, the host"): what one UGV and the UAV
decide at each step, over their own memory records, from their inbox and what they sense. Nothing here
knows the simulator or the scenario file.

    from airground.brain import ugv_step, uav_step, Sensed, Inbox, new_memories
"""

from ..lazy import exports

_EXPORTS = {
    "ugv_step": "ugv", "ugv_decide": "ugv", "ugv_receive": "ugv", "ugv_fail": "ugv", "hear_uav": "ugv",
    "known_target": "ugv", "Sensed": "ugv",
    "uav_step": "uav", "uav_mission": "uav", "uav_control": "uav",
    "Inbox": "inbox", "new_inbox": "inbox", "receive": "inbox",
    "new_memories": "records", "new_uav_memory": "records", "new_record": "records",
}
__all__ = sorted(_EXPORTS)
# Lazy, so that the records can be imported by the laws' own packages without a cycle.
__getattr__ = exports(__name__, _EXPORTS)
