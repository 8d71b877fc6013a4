"""Frames and signals: vehicle profiles, signal decoding, the bench's protected frames, CRC."""
