"""The simulated device (`sim://`): scripted gestures with the timing and noise of real ones."""
