"""Configuration, security helpers and problem details for the HTTP service."""
