"""Source-term estimation: a particle filter over the source, and the path to its estimate."""
