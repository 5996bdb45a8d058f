"""The Train and Tuning tabs: λ settings, runs and their table, live previews, λ sweeps."""
