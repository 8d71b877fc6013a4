"""The plant on a bus and in the loop: the plant node, external ECUs, supervision, session files."""
