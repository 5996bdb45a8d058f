"""The Compare tab: ghosts with a legend, the runs' Table-1 numbers, the trade-off plot."""
