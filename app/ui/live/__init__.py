"""The Live tab: the live source, the robot following it, recording."""
