"""What every tab shares: the per-server context, the per-client view (selection, player, scene, joint plots) and small widgets."""
