"""The strategy bundle format: schema, validation, load, save."""
