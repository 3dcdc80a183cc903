"""Readers and writers: input sequences, trajectories, map files."""
