"""Each robot in its own process over Zenoh (docs/deploy.md): a node per UGV brain, one for the UAV brain,
and a world node that stands in for the robots' bodies; `airground launch` starts them all on loopback.

Needs the extra "deploy" (eclipse-zenoh). The nodes call the brains the simulator calls (brain.ugv.ugv_step,
brain.uav.uav_mission and uav_control); no kernel is defined here.
"""
