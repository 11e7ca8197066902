"""Configuration: package defaults (which are the schema) <- a YAML file <- command-line flags."""

from vospoof_companion.config.loader import ConfigError, load_config

__all__ = ["ConfigError", "load_config"]
