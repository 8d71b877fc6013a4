"""Recordings: log readers (one error policy for every format), writers, the recorder, id filters."""
