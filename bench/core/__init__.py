"""What every stage shares: the exception tree, clocks, latency statistics, where the shipped data lives."""
