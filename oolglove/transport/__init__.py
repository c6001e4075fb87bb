"""Transports: a glove opened from a URL (serial://, slcan://, can://, sim://, replay://)."""
