"""Background job running (forecasts): a runner protocol and an in-process runner."""
