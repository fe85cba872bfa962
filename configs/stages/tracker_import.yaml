# tracker_import: a take's LIBERTY bytes -> tracker.csv with host times.
# Time from measurement to the device's output, ms (LIBERTY spec: 3.5 ms).
latency_ms: 3.5
# Residual quantile of chunk delays that defines the clock envelope.
envelope_quantile: 0.02
