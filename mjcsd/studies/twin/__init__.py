"""The closed-loop twin of TU Delft's 3-inch craft: the real chain on the real airframe, its
blackbox log, and its statistics against the public flights' (`study`, `analysis`)."""
