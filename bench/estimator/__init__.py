"""The external road load F_ext from the logged vehicle's signals: offline and real time."""
