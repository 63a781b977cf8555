"""Plans simulated in dcm-sim (rapier): ``playback`` applies a plan's forces feed-forward at its
contact points; ``execute`` drives impedance-controlled hands that make real contacts. Both run
against the task's partner and release the GIL while they run."""

from ._native import SimTrace, sim_execute as execute, sim_playback as playback

__all__ = ["playback", "execute", "SimTrace"]
