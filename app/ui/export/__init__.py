"""The Export tab: safety check (limits, collisions), model download and upload."""
